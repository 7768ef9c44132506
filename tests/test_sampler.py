"""Sampler invariants: reveal-once, schedule counts, determinism, torch-only randomness."""

import pytest
import torch as th

from sb3_dvla.diffusion.denoiser import Denoiser, attention_softmax
from sb3_dvla.diffusion.diagnostics import random_denoiser, temperature_score_t
from sb3_dvla.diffusion.replay import replay_path
from sb3_dvla.diffusion.sampler import gumbel_like, sample_path, top_n_mask
from sb3_dvla.diffusion.schedule import reveal_counts

L, V = 12, 16


def make(seed: int = 0) -> tuple[Denoiser, th.Tensor]:
    """A denoiser with distributions far from uniform (4× its initial weights) and 6 conditioning rows."""
    return random_denoiser(seed, n_tokens=L, n_bins=V)


def counts_for(ks: list[int], schedule: str = "cosine") -> th.Tensor:
    k_max = max(ks)
    return th.tensor([reveal_counts(L, k, schedule) + [0] * (k_max - k) for k in ks])


def test_top_n_mask_per_row_counts():
    scores = th.tensor([[0.1, 0.9, 0.5, -float("inf")], [3.0, 2.0, 1.0, 0.0]])
    mask = top_n_mask(scores, th.tensor([2, 1]))
    assert mask.tolist() == [[False, True, True, False], [True, False, False, False]]


def test_gumbel_statistics():
    th.manual_seed(0)
    g = gumbel_like(th.empty(200_000))
    # Gumbel(0, 1): mean = Euler-Mascheroni constant, variance = pi^2 / 6
    assert abs(g.mean().item() - 0.5772) < 0.01
    assert abs(g.var().item() - 1.6449) < 0.03


@pytest.mark.parametrize("ks", [[1] * 6, [2] * 6, [4] * 6, [12] * 6, [1, 2, 4, 8, 3, 12]])
@pytest.mark.parametrize("deterministic", [False, True])
def test_each_position_revealed_once_with_scheduled_counts(ks, deterministic):
    net, cond = make()
    counts = counts_for(ks)
    with th.no_grad():
        out = sample_path(net, cond, counts, deterministic=deterministic)
    tokens, steps = out.path
    assert ((tokens >= 0) & (tokens < V)).all()  # no [MASK] left
    assert (steps >= 0).all()  # every position got exactly one reveal step
    for b, k in enumerate(ks):
        per_step = th.bincount(steps[b], minlength=k)
        assert per_step.tolist() == counts[b, :k].tolist()
    assert out.path.n_steps.tolist() == ks


def test_deterministic_is_deterministic_and_greedy():
    net, cond = make()
    counts = counts_for([4] * 6)
    with th.no_grad():
        th.manual_seed(1)
        a = sample_path(net, cond, counts, deterministic=True)
        th.manual_seed(2)
        b = sample_path(net, cond, counts, deterministic=True)
        # the first step reveals the most confident masked positions, with their argmax tokens
        logits, _ = net(cond, th.full((6, L), V))
    assert th.equal(a.path.tokens, b.path.tokens) and th.equal(a.path.steps, b.path.steps)
    logp = th.log_softmax(logits, -1)
    conf, best = logp.max(-1)
    first = a.path.steps == 0
    n0 = counts[0, 0].item()
    assert th.equal(first, top_n_mask(conf, th.full((6,), n0)))
    assert th.equal(a.path.tokens[first], best[first])


def test_stochastic_paths_vary_and_follow_torch_seed():
    net, cond = make()
    counts = counts_for([4] * 6)
    with th.no_grad():
        th.manual_seed(3)
        a = sample_path(net, cond, counts)
        th.manual_seed(3)
        b = sample_path(net, cond, counts)
        c = sample_path(net, cond, counts)
    assert th.equal(a.path.tokens, b.path.tokens) and th.equal(a.path.steps, b.path.steps)
    assert not (th.equal(a.path.tokens, c.path.tokens) and th.equal(a.path.steps, c.path.steps))


def reference_replay(net: Denoiser, cond: th.Tensor, tokens: th.Tensor, steps: th.Tensor, temperature: float):
    """Unbatched loop over rows and steps: the definition of the path log-prob and entropy."""
    log_probs, entropies = [], []
    for b in range(tokens.shape[0]):
        lp, ent = th.zeros(()), th.zeros(())
        for k in range(int(steps[b].max()) + 1):
            x_k = th.where(steps[b] < k, tokens[b], th.full_like(tokens[b], V))
            logits, _ = net(cond[b : b + 1], x_k[None])
            logp = th.log_softmax(logits[0] / temperature, -1)
            for i in range(L):
                if steps[b, i] == k:
                    lp = lp + logp[i, tokens[b, i]]
                    ent = ent - (logp[i].exp() * logp[i]).sum()
        log_probs.append(lp)
        entropies.append(ent)
    return th.stack(log_probs), th.stack(entropies)


@pytest.mark.parametrize("temperature", [1.0, 0.7])
def test_batched_replay_matches_rollout_and_reference_loop(temperature):
    net, cond = make()
    counts = counts_for([1, 2, 4, 8, 3, 12])
    with th.no_grad():
        out = sample_path(net, cond, counts, temperature=temperature)
        rep = replay_path(net, cond, out.path, temperature=temperature)
        ref_lp, ref_ent = reference_replay(net, cond, *out.path, temperature)
    assert th.allclose(rep.log_prob, out.log_prob, atol=1e-5, rtol=0)
    assert th.allclose(rep.log_prob, ref_lp, atol=1e-5, rtol=0)
    assert th.allclose(rep.entropy, ref_ent, atol=1e-4, rtol=0)
    assert th.allclose(rep.h0, out.h0, atol=1e-6)
    assert (out.log_prob < -1.0).all()  # non-trivial distributions: the check could fail


def test_final_step_mode_is_the_last_transition_only():
    net, cond = make()
    counts = counts_for([1, 2, 4, 8, 3, 12])
    with th.no_grad():
        th.manual_seed(5)
        traj = sample_path(net, cond, counts)
        th.manual_seed(5)
        final = sample_path(net, cond, counts, log_prob_mode="final_step")
        rep = replay_path(net, cond, final.path, log_prob_mode="final_step")
    assert th.equal(traj.path.tokens, final.path.tokens)  # the mode changes the log-prob, never the sampling
    assert th.allclose(rep.log_prob, final.log_prob, atol=1e-5, rtol=0)
    k1 = counts[:, 1] == 0
    assert th.allclose(final.log_prob[k1], traj.log_prob[k1], atol=1e-6)  # K = 1: identical
    assert (final.log_prob[~k1] > traj.log_prob[~k1]).all()  # K > 1: strictly fewer (negative) terms


def score_mean_t(confidence: str, k: int) -> float:
    """The temperature-score t-statistic (``sb3_dvla.diffusion.diagnostics``) on 6 × 2,000 paths of ``make()``."""
    net, cond = make()
    return temperature_score_t(net, cond, k, confidence)  # type: ignore[arg-type]


@pytest.mark.parametrize("k", [1, 2, 4])
def test_max_confidence_choice_keeps_the_path_log_prob_unbiased(k):
    # choosing U_k from p_θ before the tokens (paper Alg. 1): the token term's score has mean zero
    assert abs(score_mean_t("max", k)) < 4.5


def test_sampled_token_confidence_biases_the_path_log_prob():
    # ranking positions by the drawn token's probability sharpens the revealed tokens: a score mean far from 0
    assert score_mean_t("sampled", 1) == score_mean_t("max", 1)  # K = 1 reveals everything: no choice
    assert score_mean_t("sampled", 2) < -20
    assert score_mean_t("sampled", 4) < -20


def test_greedy_decoding_is_the_same_for_both_confidences():
    net, cond = make()
    counts = counts_for([1, 2, 4, 8, 3, 12])
    with th.no_grad():
        a = sample_path(net, cond, counts, deterministic=True, confidence="max")
        b = sample_path(net, cond, counts, deterministic=True, confidence="sampled")
    assert th.equal(a.path.tokens, b.path.tokens) and th.equal(a.path.steps, b.path.steps)
    assert th.equal(a.log_prob, b.log_prob)


def composed_hidden(net: Denoiser, cond: th.Tensor, x: th.Tensor) -> th.Tensor:
    """The final (normed) hidden states ``(B, C + S, E)``, every submodule called as a module."""
    b, g = x.shape[0], net.group_size
    slots = net.token_embed(x.view(b, net.n_tokens // g, g) + net._member_offset).sum(dim=2)
    h = th.cat([cond, slots + net.pos_embed], dim=1)
    for blk in net.blocks:
        _, s, e = h.shape
        q, k, v = blk.qkv(blk.norm1(h)).view(b, s, 3, blk.n_heads, e // blk.n_heads).permute(2, 0, 3, 1, 4)
        attn = attention_softmax(q @ k.transpose(-2, -1) * blk.scale) @ v
        h = h + blk.proj(attn.transpose(1, 2).reshape(b, s, e))
        h = h + blk.mlp(blk.norm2(h))
    return net.norm(h)


def module_composed_pass(net: Denoiser, cond: th.Tensor, x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """The denoising pass written with every submodule called as a module (the form before the functional
    fast path): the published models' outputs depend on the two agreeing to the bit."""
    b, h = x.shape[0], composed_hidden(net, cond, x)
    return net.logits(h[:, net.n_cond_tokens :]).view(b, net.n_tokens, net.n_bins), h[:, 0]


@pytest.mark.parametrize("group_size", [1, 4])
@pytest.mark.parametrize("inference", [False, True])
def test_functional_pass_equals_the_module_composed_pass_bit_for_bit(group_size, inference):
    th.manual_seed(3)
    net = Denoiser(features_dim=5, n_tokens=L, n_bins=V, embed_dim=32, n_layers=2, n_heads=4, group_size=group_size)
    with th.no_grad():
        for p in net.parameters():
            p.normal_()  # non-zero biases and norm affines, so that a dropped term would show
    x = th.randint(0, V + 1, (6, L))  # V is [MASK]
    with th.inference_mode(inference):
        cond = net.condition(th.randn(6, 5))
        for got, want in zip(net(cond, x), module_composed_pass(net, cond, x), strict=True):
            assert th.equal(got, want)


@pytest.mark.parametrize("group_size", [1, 4])
def test_ordinal_head_adds_a_discretised_gaussian_over_the_bins(group_size):
    """``z_{i,v} = free_{i,v} − softplus(β·h + c)·(v − m)²/2`` with ``m = (V−1)/2 + (V/2)(α·h + a)``, computed
    token by token from the hidden states."""
    th.manual_seed(5)
    net = Denoiser(features_dim=5, n_tokens=L, n_bins=V, embed_dim=32, group_size=group_size, output_head="ordinal")
    with th.no_grad():
        for p in net.parameters():
            p.normal_()
    x = th.randint(0, V + 1, (3, L))
    with th.no_grad():
        cond = net.condition(th.randn(3, 5))
        logits, h0 = net(cond, x)
        hidden = composed_hidden(net, cond, x)
        free = net.logits(hidden[:, net.n_cond_tokens :]).view(3, L, V)
    assert net.ordinal is not None
    expected = th.empty(3, L, V)
    for b in range(3):
        for i in range(L):
            slot, member = divmod(i, group_size)
            pre = net.ordinal.weight @ hidden[b, net.n_cond_tokens + slot] + net.ordinal.bias
            centre = (V - 1) / 2 + V / 2 * pre[member]
            precision = th.log1p(th.exp(pre[group_size + member]))
            expected[b, i] = free[b, i] - precision / 2 * (th.arange(V) - centre) ** 2
    assert th.allclose(logits, expected, rtol=1e-4, atol=1e-3)
    assert th.equal(h0, hidden[:, 0])
    assert not th.allclose(logits, free, atol=1.0)  # the term is really there


def test_untrained_ordinal_head_is_the_categorical_one_plus_a_fixed_shallow_bowl():
    th.manual_seed(6)
    x, features = th.full((4, L), 64), th.randn(4, 5)
    nets = {
        head: Denoiser(features_dim=5, n_tokens=L, n_bins=64, output_head=head) for head in ("categorical", "ordinal")
    }
    shared = {k: v for k, v in nets["ordinal"].state_dict().items() if not k.startswith("ordinal.")}
    nets["categorical"].load_state_dict(shared)  # the same weights but the ordinal layer
    with th.no_grad():
        free, _ = nets["categorical"](nets["categorical"].condition(features), x)
        logits, _ = nets["ordinal"](nets["ordinal"].condition(features), x)
    bowl = th.nn.functional.softplus(th.tensor(-6.0)) / 2 * (th.arange(64) - 31.5) ** 2
    assert th.allclose(logits, free - bowl, atol=1e-5)
    assert bowl.max() < 1.3  # nearly as flat as the categorical start


def test_equal_scores_are_revealed_in_position_order():
    """Ties (a saturated greedy confidence is exactly 0) go to the lower position, as ONNX's TopK breaks them;
    without ties the mask is topk's."""
    scores = th.tensor([[0.0, -1.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0] * 4])
    assert th.nonzero(top_n_mask(scores, th.tensor([6])))[:, 1].tolist() == [0, 2, 3, 5, 6, 7]
    gen = th.Generator().manual_seed(0)
    scores, n = th.randn(64, 32, generator=gen), th.randint(1, 32, (64,), generator=gen)
    scores[:, 5] = float("-inf")  # a revealed position
    expected = th.zeros_like(scores, dtype=th.bool)
    for b in range(64):
        expected[b, scores[b].topk(int(n[b])).indices] = True
    assert th.equal(top_n_mask(scores, n), expected) and not top_n_mask(scores, n)[:, 5].any()
