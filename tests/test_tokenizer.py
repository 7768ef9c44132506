import numpy as np
import pytest
from gymnasium import spaces

from sb3_dvla import ActionTokenizer


def test_round_trip_within_half_bin():
    space = spaces.Box(low=np.array([-1.0, 0.0, -3.0]), high=np.array([1.0, 10.0, 5.0]), dtype=np.float32)
    tok = ActionTokenizer(space, n_bins=17)
    rng = np.random.default_rng(0)
    a = rng.uniform(space.low, space.high, size=(1000, 1, 3)).astype(np.float32)
    back = tok.decode(tok.encode(a))
    assert back.shape == a.shape
    assert np.all(np.abs(back - a) <= tok.bin_width[0] / 2 + 1e-6)
    # the bounds themselves land in the end bins
    edges = tok.encode(np.stack([space.low, space.high])[:, None, :])
    assert edges[0].tolist() == [0, 0, 0] and edges[1].tolist() == [16, 16, 16]


def test_chunk_layout_and_positions():
    space = spaces.Box(-1.0, 1.0, (4, 3), dtype=np.float32)
    tok = ActionTokenizer(space, n_bins=8)
    assert (tok.chunk_size, tok.action_dim, tok.n_tokens) == (4, 3, 12)
    assert tok.position(0) == (0, 0) and tok.position(5) == (1, 2) and tok.position(11) == (3, 2)
    chunk = np.zeros((4, 3), dtype=np.float32)
    chunk[1, 2] = 0.99  # only token 5 is in the top bin
    tokens = tok.encode(chunk)
    assert tokens.shape == (12,) and tokens[5] == 7 and (np.delete(tokens, 5) == 4).all()
    with pytest.raises(IndexError):
        tok.position(12)


@pytest.mark.parametrize(
    "space, match",
    [
        (spaces.Discrete(3), "Box"),
        (spaces.Box(-np.inf, np.inf, (2,)), "finite bounds"),
        (spaces.Box(-1, 1, (2, 2, 2)), r"\(H, D\)"),
    ],
)
def test_bad_spaces_raise(space, match):
    with pytest.raises(ValueError, match=match):
        ActionTokenizer(space, n_bins=8)


def test_bad_bins_raise():
    with pytest.raises(ValueError, match="n_bins"):
        ActionTokenizer(spaces.Box(-1, 1, (2,)), n_bins=1)
