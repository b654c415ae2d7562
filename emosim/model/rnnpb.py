"""The Elman-style RNNPB with hand-written BPTT (no autograd).

Network, for a batch of B sequences x_0..x_{T-1} (features D) with PB vectors
pb = sigmoid(rho) (B, P):

    u_0 = x_0,   u_t = (1 - alpha) x_t + alpha y_{t-1}        (closed-loop mix)
    a_t = W_in u_t + W_pb pb + W_hh h_{t-1} + b,   h_{-1} = 0
    h_t = tanh(a_t)                                            (H hidden units)
    y_t = W_out h_t + c                                        (prediction of x_{t+1})

Cost C = k/2 sum_{t,d} m_t (y_t - x_{t+1})^2, with k = 1 (summed, the paper)
or 1 / (count of terms) (mean), and m_t a 0/1 mask over time steps.

Why hand-written: substituting u_t gives a_t = P_t + h_{t-1} M^T with
M = W_hh + alpha W_in W_out, so each time step costs one (B, H) x (H, H)
matmul forwards and one backwards; every weight gradient is then a single
large matmul over all time steps at once. The gradient is the exact gradient
of C including the path through the fed-back predictions (tests check it
against finite differences).

Speed: the two sequential loops are compiled with numba (a BLAS call plus
one fused element-wise pass per step; float32 uses a vectorised rational tanh
accurate to ~3e-7), the large products run on torch's BLAS into reused
buffers, and every other pass over the data is fused into those loops.
bench/rnnpb.py measures it against torch's nn.RNN + autograd. Measured
and not taken: hand-written numba loops for the (10, 100) x (100, 100)
step (5.2-7.4 us against BLAS's 1.7 us), and the recurrence split over two
threads by halves of the batch (1.6 -> 1.5 ms per forward loop: a 5-row
step costs BLAS about as much as a 10-row one).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import torch

from emosim.errors import ModelError, ShapeError

__all__ = ["RNNPB", "SinglePBGradient", "WindowPredictor", "Trace", "PARAM_NAMES", "pb_from_rho", "rho_from_pb"]

PARAM_NAMES: tuple[str, ...] = ("W_in", "W_pb", "W_hh", "b", "W_out", "c")


# ------------------------------------------------------------------ kernels
# The two sequential loops (forward h_t, backward dA_t) are all that cannot be
# one big matmul. They run as numba-compiled loops that call BLAS for the
# (B, H) x (H, H) product and fuse the element-wise work (bias, tanh, dtanh,
# the running sum of dA) into one pass, so a step costs one small GEMM and
# no Python. Without numba (or in float64, whose forward needs numpy's
# correctly rounded tanh) the same loops run as numpy calls per step.

_TANH32_CLAMP = 7.90531110763549805  # beyond it tanh rounds to +-1 in float32


def _build_kernels():
    """The numba kernels, compiled lazily (on first use, cached on disk), or None without numba."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; numpy loops still work
        return None
    # numpy error model: no zero-division checks, so loops vectorise; contract: fused multiply-adds.
    jit = numba.njit(cache=True, error_model="numpy", fastmath={"contract"})

    # The element-wise loops run over each step's contiguous (B, H) block as one flat vector, so
    # they vectorise without a remainder per row.
    @jit
    def forward32(pre, scale, bias0, bias, M_T, Hs, Hcopy):
        # Hs[t + 1] = tanh(Hs[t] @ M_T + s_t pre[t] + bias_t), s_0 = 1, bias_0 = bias0, Hs[0] = 0;
        # each h_{t-1} is also written to Hcopy[t] (a strided view) if Hcopy has rows.
        T1, B, H = pre.shape
        n = B * H
        hi = np.float32(_TANH32_CLAMP)
        Hs[0] = 0.0
        if Hcopy.shape[0] > 0:
            Hcopy[0] = 0.0
        for t in range(T1):
            np.dot(Hs[t], M_T, Hs[t + 1])
            s = scale if t > 0 else np.float32(1.0)
            bb = (bias if t > 0 else bias0).reshape(n)
            o, p = Hs[t + 1].reshape(n), pre[t].reshape(n)
            for i in range(n):
                # tanh(a): Eigen's float32 rational tanh (the one XLA and TensorFlow use), written out
                # here (a jitted helper would keep the kernel out of numba's disk cache). Max error
                # ~3e-7 absolute on [-10, 10] against float64 tanh (numpy's float32 tanh: 6e-8),
                # below a 100-term float32 matmul's rounding, and unlike libm's tanhf it vectorises.
                # NaN passes through the clamp (both comparisons are false).
                a = o[i] + (s * p[i] + bb[i])
                a = hi if a > hi else a
                a = -hi if a < -hi else a
                a2 = a * a
                num = np.float32(-2.76076847742355e-16)
                num = num * a2 + np.float32(2.00018790482477e-13)
                num = num * a2 + np.float32(-8.60467152213735e-11)
                num = num * a2 + np.float32(5.12229709037114e-08)
                num = num * a2 + np.float32(1.48572235717979e-05)
                num = num * a2 + np.float32(6.37261928875436e-04)
                num = num * a2 + np.float32(4.89352455891786e-03)
                den = np.float32(1.19825839466702e-06)
                den = den * a2 + np.float32(1.18534705686654e-04)
                den = den * a2 + np.float32(2.26843463243900e-03)
                den = den * a2 + np.float32(4.89352518554385e-03)
                o[i] = a * num / den
            if t + 1 < Hcopy.shape[0]:
                Hcopy[t + 1] = Hs[t + 1]

    @jit
    def backward(E, M, Hs, dsum, buf, one):
        # In place E -> dA: dA[t] = (E[t] + dA[t + 1] @ M) * (1 - h_t^2), h_t = Hs[t + 1];
        # dsum (B, H) float64 = sum_t dA[t]. `one` has E's dtype (a float literal would promote to float64).
        T1, B, H = E.shape
        n = B * H
        buf[:] = 0.0
        dsum[:] = 0.0
        bf, ds = buf.reshape(n), dsum.reshape(n)
        for t in range(T1 - 1, -1, -1):
            if t < T1 - 1:
                np.dot(E[t + 1], M, buf)
            e, h = E[t].reshape(n), Hs[t + 1].reshape(n)
            for i in range(n):
                v = (bf[i] + e[i]) * (one - h[i] * h[i])
                e[i] = v
                ds[i] += v

    @jit
    def output_error(Y, c, target, mask, k, acc, csum):
        # In place Y -> e = k r, r = mask (Y + c - target); acc += r^2 and csum += k r per (b, d), summed
        # over t in float64. Y, target contiguous (T-1, B, D); acc, csum (B, D).
        T1, B, D = Y.shape
        n = B * D
        cc = np.empty(n, Y.dtype)
        mm = np.empty(n, Y.dtype)
        for b in range(B):
            cc[b * D:(b + 1) * D] = c
        ac, cs = acc.reshape(n), csum.reshape(n)
        ac[:] = 0.0
        cs[:] = 0.0
        for t in range(T1):
            for b in range(B):
                mm[b * D:(b + 1) * D] = mask[t, b]
            y, g = Y[t].reshape(n), target[t].reshape(n)
            for i in range(n):
                r = (y[i] + cc[i] - g[i]) * mm[i]
                y[i] = k * r
                ac[i] += r * r
                cs[i] += k * r

    @jit
    def closed_loop_inputs(x, Y, alpha, beta, U):
        # U[0] = x[0], U[t] = beta x[t] + alpha Y[t - 1] (beta = 1 - alpha): the inputs the network saw.
        T1, B, D = U.shape
        U[0] = x[0]
        for t in range(1, T1):
            for b in range(B):
                for d in range(D):
                    U[t, b, d] = beta * x[t, b, d] + alpha * Y[t - 1, b, d]

    return dict(forward32=forward32, backward=backward, output_error=output_error,
                closed_loop_inputs=closed_loop_inputs)


_KERNELS: dict | None | bool = False  # False: not built yet
USE_NUMBA = True  # set False to force the numpy loops (tests compare both)


def _kernels() -> dict | None:
    global _KERNELS
    if not USE_NUMBA:
        return None
    if _KERNELS is False:
        _KERNELS = _build_kernels()
    return _KERNELS


def _recur_forward(pre: np.ndarray, scale: float, bias0: np.ndarray, bias: np.ndarray,
                   M_T: np.ndarray, Hs: np.ndarray, Hcopy: np.ndarray | None = None) -> None:
    """Hs[0] = 0, Hs[t + 1] = tanh(Hs[t] @ M_T + s_t pre[t] + bias_t) in place.

    Args:
        pre: (T-1, B, H) contiguous input projections; may be overwritten.
        scale: s_t for t >= 1 (s_0 = 1): 1 - alpha in closed loop.
        bias0, bias: (B, H) contiguous constant terms of step 0 and of steps >= 1.
        M_T: (H, H) contiguous recurrent matrix, transposed.
        Hs: (T, B, H) contiguous states.
        Hcopy: optional (T-1, B, H) view that also gets Hs[:-1] (h_{t-1} beside u_t).
    """
    k = _kernels() if pre.dtype == np.float32 else None
    if k is not None:
        k["forward32"](pre, np.float32(scale), bias0, bias, M_T, Hs,
                       Hs[:0] if Hcopy is None else Hcopy)
        return
    if scale != 1.0:
        pre[1:] *= scale
    pre[1:] += bias
    pre[0] += bias0
    Hs[0] = 0.0
    for t in range(pre.shape[0]):
        out = Hs[t + 1]
        np.dot(Hs[t], M_T, out=out)
        out += pre[t]
        np.tanh(out, out=out)
    if Hcopy is not None:
        Hcopy[...] = Hs[:-1]


def _recur_backward(E: np.ndarray, M: np.ndarray, Hs: np.ndarray, dsum: np.ndarray) -> None:
    """In place E -> dA, dA[t] = (E[t] + dA[t + 1] @ M) * (1 - h_t^2), backwards from the last step.

    Args:
        E: (T-1, B, H) contiguous dC/dh_t without the recurrent path; overwritten with dA = dC/da_t.
        M: (H, H) contiguous recurrent matrix.
        Hs: (T, B, H) contiguous forward states (h_t = Hs[t + 1]).
        dsum: (B, H) float64 output, sum over t of dA[t].
    """
    k = _kernels()
    buf = np.empty_like(E[0])
    if k is not None:
        k["backward"](E, M, Hs, dsum, buf, E.dtype.type(1.0))
        return
    T1 = E.shape[0]
    E[T1 - 1] *= 1.0 - Hs[T1] * Hs[T1]
    for t in range(T1 - 2, -1, -1):
        np.dot(E[t + 1], M, out=buf)
        buf += E[t]
        np.multiply(buf, 1.0 - Hs[t + 1] * Hs[t + 1], out=E[t])
    np.sum(E, axis=0, dtype=np.float64, out=dsum)


def _output_error(Y: np.ndarray, c: np.ndarray, target: np.ndarray, mask: np.ndarray, k: float,
                  acc: np.ndarray, csum: np.ndarray) -> None:
    """In place Y -> e = k r, r = mask (Y + c - target); acc, csum (B, D) = sums over t of r^2 and e.

    Args:
        Y: (T-1, B, D) contiguous predictions without c.
        c: (D,) output bias.
        target: (T-1, B, D) contiguous targets.
        mask: (T-1, B) step weights.
        k: cost factor.
    """
    kern = _kernels()
    if kern is not None:
        kern["output_error"](Y, c, target, mask, Y.dtype.type(k), acc, csum)
        return
    Y += c
    Y -= target
    Y *= mask[:, :, None]
    np.sum(Y * Y, axis=0, dtype=np.float64, out=acc)
    Y *= k
    np.sum(Y, axis=0, dtype=np.float64, out=csum)


def _closed_loop_inputs(x: np.ndarray, Y: np.ndarray, alpha: float, U: np.ndarray) -> None:
    """U[0] = x[0], U[t] = (1 - alpha) x[t] + alpha Y[t - 1] for U (T-1, B, D)."""
    kern = _kernels()
    if kern is not None:
        kern["closed_loop_inputs"](x, Y, U.dtype.type(alpha), U.dtype.type(1.0 - alpha), U)
        return
    U[0] = x[0]
    np.multiply(x[1:U.shape[0]], 1.0 - alpha, out=U[1:])
    U[1:] += alpha * Y[:-1]


def rho_from_pb(pb: np.ndarray) -> np.ndarray:
    """Internal value rho = logit(PB) (numpy, float64), PB clipped into (0, 1): the inverse of `pb_from_rho`."""
    p = np.clip(np.asarray(pb, dtype=np.float64), 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def pb_from_rho(rho: torch.Tensor) -> torch.Tensor:
    """PB = sigmoid(rho): the bounded PB activation of the internal value rho."""
    return torch.sigmoid(rho)


@dataclasses.dataclass
class Trace:
    """What the forward pass keeps for BPTT (time-major).

    Attributes:
        U: (T-1, B, D) the actual inputs u_t.
        Hs: (T, B, H) hidden states with Hs[0] = h_{-1} = 0, Hs[t+1] = h_t.
        Y: (T-1, B, D) predictions y_t of x_{t+1}.
        pb: (B, P) the PB used.
        alpha: closed-loop mix used.
    """

    U: torch.Tensor
    Hs: torch.Tensor
    Y: torch.Tensor
    pb: torch.Tensor
    alpha: float


class RNNPB:
    """Weights of one RNNPB and its forward / BPTT / closed-loop kernels.

    loss_and_grads reuses scratch buffers kept on the instance, so one
    instance must not run it from two threads at once.

    Args:
        input_dim: feature size D.
        hidden: H.
        pb_size: P.
        seed: weight-init seed.
        dtype: torch dtype of all tensors.
    """

    def __init__(self, input_dim: int, hidden: int = 100, pb_size: int = 2, seed: int = 0,
                 dtype: torch.dtype = torch.float32):
        self.input_dim, self.hidden, self.pb_size, self.dtype = int(input_dim), int(hidden), int(pb_size), dtype
        g = torch.Generator().manual_seed(int(seed))
        D, H, P = self.input_dim, self.hidden, self.pb_size

        def uni(shape, fan_in):
            bound = 1.0 / math.sqrt(fan_in)
            return (torch.rand(shape, generator=g, dtype=torch.float64) * 2 - 1) * bound

        self.params: dict[str, torch.Tensor] = {
            "W_in": uni((H, D), D),
            "W_pb": uni((H, P), 1.0) * 0.5,  # PB must be able to move the dynamics noticeably
            "W_hh": torch.randn((H, H), generator=g, dtype=torch.float64) * (0.9 / math.sqrt(H)),
            "b": torch.zeros(H, dtype=torch.float64),
            "W_out": uni((D, H), H),
            "c": torch.zeros(D, dtype=torch.float64),
        }
        self.params = {k: v.to(dtype) for k, v in self.params.items()}
        self._scratch: dict[tuple, dict[str, np.ndarray]] = {}

    # ----------------------------------------------------------------- state
    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of the weight tensors."""
        return {k: v.clone() for k, v in self.params.items()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Replace the weights (shapes must match)."""
        for k in PARAM_NAMES:
            if k not in state:
                raise ModelError(f"weights: missing tensor {k!r}")
            if tuple(state[k].shape) != tuple(self.params[k].shape):
                raise ModelError(f"weights {k}: expected shape {tuple(self.params[k].shape)}, got {tuple(state[k].shape)}")
            self.params[k] = state[k].to(self.dtype).clone()

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor], dtype: torch.dtype = torch.float32) -> "RNNPB":
        """A network with the given weights."""
        H, D = state["W_in"].shape
        net = cls(D, H, state["W_pb"].shape[1], dtype=dtype)
        net.load_state_dict(state)
        return net

    def to(self, dtype: torch.dtype) -> "RNNPB":
        """Cast in place; returns self."""
        self.dtype = dtype
        self.params = {k: v.to(dtype) for k, v in self.params.items()}
        return self

    def _check(self, x: torch.Tensor, rho: torch.Tensor) -> None:
        if x.ndim != 3 or x.shape[2] != self.input_dim or x.shape[0] < 2:
            raise ShapeError("RNNPB input", f"(T >= 2, B, {self.input_dim})", tuple(x.shape))
        if rho.shape != (x.shape[1], self.pb_size):
            raise ShapeError("RNNPB rho", f"({x.shape[1]}, {self.pb_size})", tuple(rho.shape))

    # --------------------------------------------------------------- kernels
    def _new_buffers(self, T: int, B: int) -> dict[str, np.ndarray]:
        """Arrays of one pass: "Hs" (T, B, H); "PA" (T-1, B, H) the input projections, then dA;
        "Y" (T-1, B, D) the predictions, then dC/dy; "UH" (T-1, B, D + H) [u_t | h_{t-1}] per row in
        closed loop, where U must be built anyway: the W_in and W_hh gradients are then one matmul."""
        dt = torch.empty(0, dtype=self.dtype).numpy().dtype
        D, H = self.input_dim, self.hidden
        return {"Hs": np.empty((T, B, H), dt), "PA": np.empty((T - 1, B, H), dt),
                "Y": np.empty((T - 1, B, D), dt), "UH": np.empty((T - 1, B, D + H), dt)}

    def _buffers(self, T: int, B: int) -> dict[str, np.ndarray]:
        """Reused scratch of loss_and_grads for one (T, B): fresh multi-MB arrays cost page faults
        on every epoch. A few shapes are kept (recognition alternates window sizes)."""
        key = (T, B, self.dtype)
        bufs = self._scratch.get(key)
        if bufs is None:
            bufs = self._new_buffers(T, B)
            if len(self._scratch) >= 4:
                self._scratch.pop(next(iter(self._scratch)))
            self._scratch[key] = bufs
        return bufs

    def _forward(self, x: torch.Tensor, rho: torch.Tensor, alpha: float, bufs: dict[str, np.ndarray],
                 add_c: bool, fill_U: bool) -> tuple[Trace, bool]:
        """The forward pass of contiguous x into `bufs`. Trace.Y holds c only where the returned flag
        is True (asked for, or needed for the closed-loop U); Trace.U is filled only if `fill_U`."""
        p = self.params
        T, B, D = x.shape
        H = self.hidden
        Hs, Pre, Y = (torch.from_numpy(bufs[k]) for k in ("Hs", "PA", "Y"))
        pb = pb_from_rho(rho)
        W_in, W_hh, W_out = p["W_in"], p["W_hh"], p["W_out"]
        # a_t = s_t (W_in x_t) + bias_t + h_{t-1} M^T: everything but the last term for all t in one
        # matmul; the scale and the constants are added inside the recurrence, not as extra passes.
        const = pb @ p["W_pb"].T + p["b"]  # (B, H)
        torch.mm(x[:-1].reshape(-1, D), W_in.T, out=Pre.view(-1, H))
        if alpha:
            bias = const + alpha * (W_in @ p["c"])
            M_T = (W_hh + alpha * (W_in @ W_out)).T.contiguous()
        else:
            bias, M_T = const, W_hh.T.contiguous()
        closed_U = bool(fill_U and alpha)
        _recur_forward(bufs["PA"], 1.0 - alpha, const.contiguous().numpy(), bias.contiguous().numpy(),
                       M_T.numpy(), bufs["Hs"], bufs["UH"][:, :, D:] if closed_U else None)
        torch.mm(Hs[1:].view(-1, H), W_out.T, out=Y.view(-1, D))
        add_c = add_c or closed_U
        if add_c:
            Y += p["c"]
        U = x[:-1]
        if closed_U:  # u_t = (1 - alpha) x_t + alpha y_{t-1}: the inputs the network actually saw
            _closed_loop_inputs(x.numpy(), bufs["Y"], alpha, bufs["UH"][:, :, :D])
            U = torch.from_numpy(bufs["UH"])[:, :, :D]
        return Trace(U=U, Hs=Hs, Y=Y, pb=pb, alpha=float(alpha)), add_c

    @torch.no_grad()
    def forward(self, x: torch.Tensor, rho: torch.Tensor, alpha: float = 0.0) -> Trace:
        """Forward pass over whole sequences.

        Args:
            x: (T, B, D) normalised features, time-major.
            rho: (B, P) internal PB values.
            alpha: closed-loop mix in [0, 1] (0 = teacher forcing).
        """
        self._check(x, rho)
        x = x.detach().contiguous()
        return self._forward(x, rho, alpha, self._new_buffers(x.shape[0], x.shape[1]), True, True)[0]

    @torch.no_grad()
    def predict(self, x: torch.Tensor, rho: torch.Tensor, alpha: float = 0.0) -> np.ndarray:
        """Predictions y_t of x_{t+1}, (T-1, B, D), as a new array: the forward pass without what BPTT keeps.

        Runs in the reused scratch buffers of `loss_and_grads` (the likelihood
        of Eq. 1 calls it every streamed frame), so the same thread rule holds.

        Args:
            x: (T, B, D) normalised features, time-major.
            rho: (B, P) internal PB values.
            alpha: closed-loop mix in [0, 1].
        """
        self._check(x, rho)
        x = x.detach().contiguous()
        bufs = self._buffers(x.shape[0], x.shape[1])
        self._forward(x, rho, alpha, bufs, True, False)
        return bufs["Y"].copy()

    def _scale(self, x: torch.Tensor, mask: torch.Tensor | None, loss: str) -> tuple[np.ndarray, float]:
        """(mask as a (T-1, B) array of x's dtype, cost factor k)."""
        T1, B = x.shape[0] - 1, x.shape[1]
        if mask is not None:
            m = mask.detach().to(x.dtype)
            m = (m.reshape(-1, 1) if m.ndim == 1 else m.reshape(m.shape[0], -1)).expand(T1, B)
            count = float(m.sum()) * x.shape[2]
            m = m.contiguous().numpy()
        else:
            count = float(T1 * B * x.shape[2])
            m = np.ones((T1, B), torch.empty(0, dtype=x.dtype).numpy().dtype)
        return m, (1.0 if loss == "sum" else 1.0 / max(count, 1.0))

    @torch.no_grad()
    def loss_and_grads(self, x: torch.Tensor, rho: torch.Tensor, alpha: float = 0.0, loss: str = "mean",
                       mask: torch.Tensor | None = None, weights: bool = True,
                       target: torch.Tensor | None = None,
                       output_grad: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
                       bptt_decay: float = 1.0,
                       ) -> tuple[float, dict[str, torch.Tensor] | None, torch.Tensor, torch.Tensor]:
        """Cost and its exact gradients by BPTT.

        Args:
            x: (T, B, D) time-major features.
            rho: (B, P) internal PB values.
            alpha: closed-loop mix.
            loss: "sum" or "mean" (see the module docstring).
            mask: optional (T-1,) or (T-1, B) 0/1 weights of the prediction steps
                (recognition windows, padding of shorter sequences).
            weights: also return weight gradients (False in recognition: PB only).
            target: (T-1, B, D) prediction targets; default x[1:] (set it when
                the inputs are noisy copies of the targets).
            output_grad: another cost of the predictions instead of the squared
                error (target, mask and loss are then unused): called with
                the predictions Y (T-1, B, D) as a float64 array, it returns
                (per-sequence cost (B,), dC/dY (T-1, B, D)); BPTT runs from there.
            bptt_decay: fraction of the gradient carried from each step to the
                one before, through h_{t-1} and the fed-back y_{t-1} (1 = the
                exact gradient). Below 1 the gradient is damped BPTT: what
                autograd gives when each recurrent input passes on only that
                fraction of its gradient (long closed-loop rollouts explode).
        Returns:
            (cost, weight grads dict or None, dC/drho (B, P), per-sequence cost (B,)).
        """
        self._check(x, rho)
        T, B, D = x.shape
        H = self.hidden
        x = x.detach().contiguous()
        bufs = self._buffers(T, B)
        tr, c_added = self._forward(x, rho, alpha, bufs, False, weights)
        p = self.params
        c = p["c"].contiguous().numpy()
        if output_grad is not None:
            if not c_added:
                bufs["Y"] += c
            seq_cost, dY = output_grad(bufs["Y"].astype(np.float64))
            bufs["Y"][...] = dY  # Y -> e = dC/dy_t without the feedback path
            csum = dY.sum(0)
            per_seq = torch.as_tensor(np.asarray(seq_cost, dtype=np.float64)).to(self.dtype)
        else:
            mask_np, k = self._scale(x, mask, loss)
            tgt = np.ascontiguousarray((x[1:] if target is None else target.detach().to(self.dtype)).numpy())
            acc, csum = np.empty((B, D)), np.empty((B, D))
            # Y -> e = dC/dy_t without the feedback path, in place; per-(b, d) sums of r^2 and of e.
            _output_error(bufs["Y"], np.zeros_like(c) if c_added else c, tgt, mask_np, k, acc, csum)
            per_seq = torch.from_numpy(0.5 * k * acc.sum(1)).to(self.dtype)
        e, dA = tr.Y, torch.from_numpy(bufs["PA"])
        dA2, e2 = dA.view(-1, H), e.view(-1, D)
        torch.mm(e2, p["W_out"], out=dA2)  # E_t = e_t W_out, made dA in place by the backward loop
        M = (p["W_hh"] + alpha * (p["W_in"] @ p["W_out"]) if alpha else p["W_hh"]).contiguous()
        if bptt_decay != 1.0:
            M = M * bptt_decay
        dsum_np = np.empty((B, H))
        _recur_backward(bufs["PA"], M.numpy(), bufs["Hs"], dsum_np)
        dsum = torch.from_numpy(dsum_np).to(self.dtype)  # sum_t dA_t per sequence
        drho = (dsum @ p["W_pb"]) * tr.pb * (1.0 - tr.pb)
        grads = None
        if weights:
            if alpha:
                # G_t = e_t + alpha W_in^T dA_{t+1}: the prediction also feeds the next input.
                e2[:-B].addmm_(dA2[B:], p["W_in"], alpha=alpha * bptt_decay)
                c_grad = e2.sum(0)
            else:
                c_grad = torch.from_numpy(csum.sum(0)).to(self.dtype)
            Hs2 = tr.Hs.view(-1, H)
            if alpha:
                R = dA2.T @ torch.from_numpy(bufs["UH"]).view(-1, D + H)  # rows of UH: [u_t | h_{t-1}]
                g_in, g_hh = R[:, :D].contiguous(), R[:, D:].contiguous()
            else:
                g_in = (x[:-1].reshape(-1, D).T @ dA2).T.contiguous()
                g_hh = dA2[B:].T @ Hs2[B:-B]  # dA_0 meets h_{-1} = 0
            grads = {
                "W_in": g_in,
                "W_pb": dsum.T @ tr.pb,
                "W_hh": g_hh,
                "b": dsum.sum(0),
                "W_out": (Hs2[B:].T @ e2).T.contiguous(),
                "c": c_grad,
            }
        return float(per_seq.sum()), grads, drho, per_seq

    @torch.no_grad()
    def generate(self, x_init: torch.Tensor, rho: torch.Tensor, n_frames: int) -> torch.Tensor:
        """Closed-loop generation.

        Args:
            x_init: (k >= 1, B, D) initial frames; they are fed teacher-forced.
            rho: (B, P) PB internal values.
            n_frames: total frames to return (including the k initial ones).
        Returns:
            (n_frames, B, D): the initial frames followed by the network's predictions.
        """
        if x_init.ndim != 3 or x_init.shape[2] != self.input_dim or x_init.shape[0] < 1:
            raise ShapeError("x_init", f"(k >= 1, B, {self.input_dim})", tuple(x_init.shape))
        p = self.params
        k, B, D = x_init.shape
        out = x_init.new_zeros((max(n_frames, k), B, D))
        out[:k] = x_init
        const = pb_from_rho(rho.to(self.dtype)) @ p["W_pb"].T + p["b"]
        h = x_init.new_zeros((B, self.hidden))
        W_in_T, W_hh_T, W_out_T = p["W_in"].T, p["W_hh"].T, p["W_out"].T
        for t in range(out.shape[0] - 1):
            h = torch.tanh(const + out[t] @ W_in_T + h @ W_hh_T)
            if t + 1 >= k:
                out[t + 1] = h @ W_out_T + p["c"]
        return out[:n_frames]

    def numpy_params(self) -> dict[str, np.ndarray]:
        """Float64 numpy copies of the weights."""
        return {k: v.double().numpy().copy() for k, v in self.params.items()}


class SinglePBGradient:
    """dC/drho for ONE sequence in float64 numpy: the streaming kernel.

    Same maths as `RNNPB.loss_and_grads(weights=False)` with B = 1, but with
    every weight-only product (M = W_hh + alpha W_in W_out, W_in c, ...)
    precomputed once and numpy's low per-call overhead, so a 60-frame window
    update costs well under a millisecond.

    Args:
        net: the (frozen) network.
        alpha: closed-loop mix of the forward pass.
        loss: "sum" or "mean".
    """

    def __init__(self, net: RNNPB, alpha: float = 0.0, loss: str = "sum"):
        p = net.numpy_params()
        self.alpha, self.loss = float(alpha), loss
        self.W_in, self.W_pb, self.b, self.W_out, self.c = p["W_in"], p["W_pb"], p["b"], p["W_out"], p["c"]
        self.M = p["W_hh"] + self.alpha * (p["W_in"] @ p["W_out"])
        self.M = np.ascontiguousarray(self.M)
        self.M_T = np.ascontiguousarray(self.M.T)
        self.W_in_T = np.ascontiguousarray(p["W_in"].T)
        self.Win_c = p["W_in"] @ p["c"]
        self.H = net.hidden

    def __call__(self, x: np.ndarray, rho: np.ndarray) -> tuple[float, np.ndarray]:
        """(cost, dC/drho (P,)) for x (T, D) normalised features and rho (P,)."""
        T = x.shape[0]
        a = self.alpha
        pb = 1.0 / (1.0 + np.exp(-rho))
        pre = (x[:-1] @ self.W_in_T)[:, None, :]  # (T-1, B=1, H)
        const = (self.W_pb @ pb + self.b)[None, :]
        Hs = np.zeros((T, 1, self.H))  # Hs[0] = h_{-1} = 0
        _recur_forward(pre, 1.0 - a, const, const + a * self.Win_c if a else const, self.M_T, Hs)
        Hn = Hs[1:, 0]
        Y = Hn @ self.W_out.T + self.c
        err = Y - x[1:]
        k = 1.0 if self.loss == "sum" else 1.0 / err.size
        cost = 0.5 * k * float((err * err).sum())
        E = ((k * err) @ self.W_out)[:, None, :]
        dsum = np.empty((1, self.H))
        _recur_backward(E, self.M, Hs, dsum)
        return cost, (dsum[0] @ self.W_pb) * pb * (1.0 - pb)


class WindowPredictor:
    """Predictions of the newest frames of a short window under K fixed PBs at once: the streaming likelihood.

    Same maths as `RNNPB.predict` on the window repeated K times (zero hidden
    state at the window start, closed-loop mix alpha), with every product
    that does not depend on the window computed once: the input projection
    W_in x_t is the same for all K PBs (one small matmul per frame), the
    recurrence runs in the compiled loop of `RNNPB.loss_and_grads`, and the
    output layer only for the frames asked for.

    Args:
        net: the (frozen) network; its dtype is kept.
        pb: (K, P) PB activations.
        alpha: closed-loop mix.
    """

    def __init__(self, net: RNNPB, pb: np.ndarray, alpha: float = 0.0):
        p = {k: v.numpy() for k, v in net.params.items()}
        dt = p["W_in"].dtype
        pb = np.atleast_2d(np.asarray(pb, dtype=dt))
        if pb.shape[1] != net.pb_size:
            raise ShapeError("PBs", f"({net.pb_size},) per PB", pb.shape)
        a = float(alpha)
        self.dtype, self.scale, self.K, self.H = dt, 1.0 - a, pb.shape[0], net.hidden
        self.W_in_T = np.ascontiguousarray(p["W_in"].T)
        self.M_T = np.ascontiguousarray((p["W_hh"] + dt.type(a) * (p["W_in"] @ p["W_out"])).T)
        self.bias0 = np.ascontiguousarray(pb @ p["W_pb"].T + p["b"])  # (K, H): step 0 sees u_0 = x_0
        self.bias = np.ascontiguousarray(self.bias0 + dt.type(a) * (p["W_in"] @ p["c"]))
        self.W_out_T = np.ascontiguousarray(p["W_out"].T)
        self.c = p["c"]

    def __call__(self, x: np.ndarray, last: int = 1) -> np.ndarray:
        """(last, K, D) predictions y_t of x_{t+1} for the last `last` steps of window x (L >= 2, D)."""
        x = np.asarray(x, dtype=self.dtype)
        n = x.shape[0] - 1
        if not 1 <= last <= n:
            raise ShapeError("predicted frames", f"1..{n}", (last,))
        pre = np.ascontiguousarray(np.broadcast_to((x[:-1] @ self.W_in_T)[:, None], (n, self.K, self.H)))
        Hs = np.empty((n + 1, self.K, self.H), self.dtype)
        _recur_forward(pre, self.scale, self.bias0, self.bias, self.M_T, Hs)
        return (Hs[n + 1 - last:] @ self.W_out_T + self.c).astype(np.float64)
