import pytest

from sb3_dvla.diffusion.schedule import reveal_counts


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
@pytest.mark.parametrize("n_tokens", [1, 2, 5, 16, 32, 64])
def test_counts_sum_to_L_with_at_least_one_per_step(schedule, n_tokens):
    for k in range(1, n_tokens + 1):
        counts = reveal_counts(n_tokens, k, schedule)
        assert len(counts) == k
        assert sum(counts) == n_tokens
        assert min(counts) >= 1


def test_known_values():
    assert reveal_counts(32, 1) == [32]
    assert reveal_counts(32, 4, "linear") == [8, 8, 8, 8]
    # cosine: masked after step k = floor(32 cos(pi (k+1) / 8)) = 29, 22, 12, 0
    assert reveal_counts(32, 4, "cosine") == [3, 7, 10, 12]


def test_impossible_settings_raise():
    with pytest.raises(ValueError, match="exceeds the 4 action tokens"):
        reveal_counts(4, 5)
    with pytest.raises(ValueError, match=">= 1"):
        reveal_counts(4, 0)
    with pytest.raises(ValueError, match="unknown schedule"):
        reveal_counts(4, 2, "exponential")
