"""RNNPB kernels: exact BPTT gradients (finite differences), shapes, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.errors import ShapeError
from emosim.model.rnnpb import PARAM_NAMES, RNNPB


def _cost(net, x, rho, alpha, loss, mask):
    return net.loss_and_grads(x, rho, alpha, loss=loss, mask=mask, weights=False)[0]


@pytest.mark.parametrize("alpha,loss,use_mask", [(0.0, "sum", False), (0.6, "mean", False), (0.3, "sum", True)])
def test_bptt_matches_finite_differences(alpha, loss, use_mask):
    g = torch.Generator().manual_seed(1)
    T, B, D = 7, 3, 4
    net = RNNPB(D, hidden=5, pb_size=2, seed=3, dtype=torch.float64)
    net.params["b"] += 0.1 * torch.randn(5, generator=g, dtype=torch.float64)
    net.params["c"] += 0.1 * torch.randn(D, generator=g, dtype=torch.float64)
    x = torch.randn(T, B, D, generator=g, dtype=torch.float64)
    rho = torch.randn(B, 2, generator=g, dtype=torch.float64)
    mask = torch.tensor([0, 0, 1, 1, 0, 1], dtype=torch.float64) if use_mask else None
    _, grads, drho, _ = net.loss_and_grads(x, rho, alpha, loss=loss, mask=mask)
    eps = 1e-6
    for name in PARAM_NAMES:
        w = net.params[name]
        flat = w.view(-1)
        idx = torch.randperm(flat.numel(), generator=g)[:6]
        for i in idx:
            old = float(flat[i])
            flat[i] = old + eps
            cp = _cost(net, x, rho, alpha, loss, mask)
            flat[i] = old - eps
            cm = _cost(net, x, rho, alpha, loss, mask)
            flat[i] = old
            num = (cp - cm) / (2 * eps)
            ana = float(grads[name].reshape(-1)[i])
            assert ana == pytest.approx(num, rel=1e-5, abs=1e-8), (name, int(i))
    for b in range(B):
        for j in range(2):
            r = rho.clone(); r[b, j] += eps
            cp = _cost(net, x, r, alpha, loss, mask)
            r[b, j] -= 2 * eps
            cm = _cost(net, x, r, alpha, loss, mask)
            assert float(drho[b, j]) == pytest.approx((cp - cm) / (2 * eps), rel=1e-5, abs=1e-8)


def test_teacher_forced_prediction_equals_generation_step():
    """With alpha=0 the forward pass predicts what a one-frame-at-a-time run predicts."""
    g = torch.Generator().manual_seed(0)
    net = RNNPB(3, hidden=6, pb_size=2, seed=0, dtype=torch.float64)
    x = torch.randn(5, 2, 3, generator=g, dtype=torch.float64)
    rho = torch.randn(2, 2, generator=g, dtype=torch.float64)
    tr = net.forward(x, rho)
    for t in range(1, 5):
        gen = net.generate(x[:t], rho, t + 1)
        assert torch.allclose(gen[t], tr.Y[t - 1])


def test_closed_loop_forward_alpha_one_equals_generate():
    g = torch.Generator().manual_seed(2)
    net = RNNPB(3, hidden=6, pb_size=2, seed=1, dtype=torch.float64)
    x = torch.randn(9, 2, 3, generator=g, dtype=torch.float64)
    rho = torch.randn(2, 2, generator=g, dtype=torch.float64)
    tr = net.forward(x, rho, alpha=1.0)
    gen = net.generate(x[:1], rho, 9)
    assert torch.allclose(gen[1:], tr.Y)


def test_same_seed_same_weights_and_shape_errors():
    a, b, c = RNNPB(4, 8, 2, seed=5), RNNPB(4, 8, 2, seed=5), RNNPB(4, 8, 2, seed=6)
    assert all(torch.equal(a.params[k], b.params[k]) for k in PARAM_NAMES)
    assert not torch.equal(a.params["W_hh"], c.params["W_hh"])
    with pytest.raises(ShapeError):
        a.forward(torch.zeros(5, 2, 3), torch.zeros(2, 2))
    with pytest.raises(ShapeError):
        a.forward(torch.zeros(5, 2, 4), torch.zeros(3, 2))


@pytest.mark.parametrize("alpha,use_mask,noisy", [(0.0, False, False), (0.5, True, False), (1.0, False, True)])
def test_float32_kernels_agree_with_float64(alpha, use_mask, noisy):
    """The float32 path (compiled loops, float32 tanh) computes the float64 path's cost and gradients
    to float32 accuracy, with buffers reused across calls and the numpy loops as a second opinion."""
    import emosim.model.rnnpb as rnnpb

    g = torch.Generator().manual_seed(4)
    T, B, D, H = 40, 3, 6, 9
    net64 = RNNPB(D, hidden=H, pb_size=2, seed=2, dtype=torch.float64)
    net64.params["b"] += 0.3 * torch.randn(H, generator=g, dtype=torch.float64)
    net64.params["c"] += 0.3 * torch.randn(D, generator=g, dtype=torch.float64)
    net32 = RNNPB.from_state_dict(net64.state_dict(), torch.float32)
    x = torch.randn(T, B, D, generator=g, dtype=torch.float64)
    rho = torch.randn(B, 2, generator=g, dtype=torch.float64)
    mask = (torch.rand(T - 1, B, generator=g) > 0.3).double() if use_mask else None
    target = x[1:] + 0.1 * torch.randn(T - 1, B, D, generator=g, dtype=torch.float64) if noisy else None
    kw = dict(loss="sum", mask=mask)
    ref = net64.loss_and_grads(x, rho, alpha, target=target, **kw)
    x32, t32 = x.float(), None if target is None else target.float()
    for use_numba in (True, False):
        rnnpb.USE_NUMBA = use_numba
        try:
            net32.loss_and_grads(x32 * 0.5, rho.float(), alpha, **kw)
            for arrays in net32._scratch.values():  # nothing may rely on what reused buffers held
                for arr in arrays.values():
                    arr.fill(np.nan)
            got = net32.loss_and_grads(x32, rho.float(), alpha, target=t32, **kw)
        finally:
            rnnpb.USE_NUMBA = True
        assert got[0] == pytest.approx(ref[0], rel=1e-5)
        for name in PARAM_NAMES:
            scale = float(ref[1][name].abs().max())
            assert torch.allclose(got[1][name].double(), ref[1][name], rtol=0, atol=1e-4 * scale), name
        assert torch.allclose(got[2].double(), ref[2], rtol=0, atol=1e-4 * float(ref[2].abs().max()))
        assert torch.allclose(got[3].double(), ref[3], rtol=1e-5)
    tr32, tr64 = net32.forward(x32, rho.float(), alpha), net64.forward(x, rho, alpha)
    for f in ("U", "Hs", "Y"):
        assert torch.allclose(getattr(tr32, f).double(), getattr(tr64, f), atol=1e-5), f


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_output_grad_hook_gives_the_squared_error_path(alpha, dtype):
    """A cost handed in as output_grad (here the same squared error) gets the built-in path's gradients."""
    g = torch.Generator().manual_seed(2)
    T, B, D = 9, 3, 4
    net = RNNPB(D, hidden=6, pb_size=2, seed=1, dtype=dtype)
    net.params["c"] += 0.1 * torch.randn(D, generator=g, dtype=torch.float64).to(dtype)
    x = torch.randn(T, B, D, generator=g, dtype=torch.float64).to(dtype)
    rho = torch.randn(B, 2, generator=g, dtype=torch.float64).to(dtype)
    target = x[1:].double().numpy()
    cost, grads, drho, per = net.loss_and_grads(x, rho, alpha, loss="sum")

    def squared_error(Y):
        r = Y - target
        return 0.5 * (r * r).sum(axis=(0, 2)), r

    cost_h, grads_h, drho_h, per_h = net.loss_and_grads(x, rho, alpha, output_grad=squared_error)
    tol = dict(rtol=1e-4, atol=1e-4) if dtype == torch.float32 else dict(rtol=1e-10, atol=1e-12)
    assert cost_h == pytest.approx(cost, rel=tol["rtol"])
    assert torch.allclose(per_h, per, **tol) and torch.allclose(drho_h, drho, **tol)
    for name in PARAM_NAMES:
        assert torch.allclose(grads_h[name], grads[name], **tol), name


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_bptt_decay_is_autograd_with_damped_backward_paths(alpha):
    """bptt_decay g scales the gradient carried one step back (through h_{t-1} and the fed-back
    y_{t-1}) by g: the same as autograd on a forward whose recurrent inputs pass g of their gradient."""
    g = torch.Generator().manual_seed(4)
    T, B, D, H, decay = 8, 3, 4, 5, 0.8
    net = RNNPB(D, hidden=H, pb_size=2, seed=2, dtype=torch.float64)
    net.params["c"] += 0.1 * torch.randn(D, generator=g, dtype=torch.float64)
    x = torch.randn(T, B, D, generator=g, dtype=torch.float64)
    rho = torch.randn(B, 2, generator=g, dtype=torch.float64)
    cost, grads, drho, _ = net.loss_and_grads(x, rho, alpha, loss="sum", bptt_decay=decay)

    W = {k: v.clone().requires_grad_(True) for k, v in net.params.items()}
    r = rho.clone().requires_grad_(True)
    damp = lambda v: decay * v + (1.0 - decay) * v.detach()  # noqa: E731 - value v, gradient decay * grad
    pb, h, y, ref = torch.sigmoid(r), torch.zeros(B, H, dtype=torch.float64), None, 0.0
    for t in range(T - 1):
        u = x[0] if t == 0 else (1 - alpha) * x[t] + alpha * damp(y)
        h = torch.tanh(u @ W["W_in"].T + pb @ W["W_pb"].T + W["b"] + damp(h) @ W["W_hh"].T)
        y = h @ W["W_out"].T + W["c"]
        ref = ref + 0.5 * ((y - x[t + 1]) ** 2).sum()
    ref.backward()
    assert cost == pytest.approx(float(ref.detach()), rel=1e-12)
    assert torch.allclose(drho, r.grad, rtol=1e-9, atol=1e-12)
    for name in PARAM_NAMES:
        assert torch.allclose(grads[name], W[name].grad, rtol=1e-9, atol=1e-12), name
    exact = net.loss_and_grads(x, rho, alpha, loss="sum")[1]
    assert not torch.allclose(exact["W_hh"], grads["W_hh"])  # the decay does change the gradient
