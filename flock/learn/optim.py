"""Adam over one flat parameter buffer, for networks small enough that per-tensor work dominates."""

from __future__ import annotations

import torch

#: Elements per padding block of ``LeanAdam(pad=True)``.
PAD = 64


class LeanAdam:
    """Adam over one flat copy of a network's parameters: one fused kernel per update.

    At a few hundred microseconds per update, the per-tensor work of ``Optimizer.step``
    (hooks, grouping, one step counter and kernel launch per tensor) is a fifth of the
    time. Here the parameters and their gradients become views of two flat buffers
    (autograd accumulates into the gradient views in place), so torch's fused Adam
    kernel runs once, on one tensor, called through ``torch.optim.adam.adam``. ``opt`` is
    an ordinary ``torch.optim.Adam`` over the flat parameter, for checkpoints and
    hyperparameters. Build it after the module is on its device and before any
    TorchScript view of it.
    """

    def __init__(self, module: torch.nn.Module, lr: float, pad: bool = False) -> None:
        params = [p for p in module.parameters() if p.requires_grad]
        #: The module's parameters, views of :attr:`flat` in order.
        self.params = params
        flat = torch.cat([p.detach().reshape(-1) for p in params])
        if pad:
            # Whole SIMD blocks: the fused kernel's scalar tail rounds differently from its vector
            # body, so an element's bits would depend on where it sits (for an ensemble member: on
            # the number of members).
            flat = torch.cat([flat, flat.new_zeros(-len(flat) % PAD)])
        self.flat = torch.nn.Parameter(flat)
        self.flat.grad = torch.zeros_like(flat)
        offset = 0
        for p in params:
            n = p.numel()
            p.data = self.flat.data[offset : offset + n].view_as(p)
            p.grad = self.flat.grad[offset : offset + n].view_as(p)
            offset += n
        fused = flat.device.type in ("cpu", "cuda")
        self.opt = torch.optim.Adam([self.flat], lr=lr, fused=fused)
        self._state: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def zero_grad(self) -> None:
        self.flat.grad.zero_()

    def step(self) -> None:
        group = self.opt.param_groups[0]
        if not group.get("fused"):
            self.opt.step()
            return
        if self._state is None:  # the first step creates the state (also after a restore)
            self.opt.step()
            st = self.opt.state[self.flat]
            self._state = (st["exp_avg"], st["exp_avg_sq"], st["step"])
            return
        from torch.optim.adam import adam

        exp_avg, exp_avg_sq, steps = self._state
        beta1, beta2 = group["betas"]
        adam(
            [self.flat], [self.flat.grad], [exp_avg], [exp_avg_sq], [], [steps],
            fused=True, amsgrad=False, beta1=beta1, beta2=beta2, lr=group["lr"],
            weight_decay=group["weight_decay"], eps=group["eps"], maximize=False,
            capturable=False, differentiable=False, grad_scale=None, found_inf=None, has_complex=False,
        )  # fmt: skip


    def prime(self) -> None:
        """Create Adam's state (zero moments, step 0) before the first step, as the first step would.

        A compiled step reads the state and cannot create it; an eager step after this
        one gives the same bits as without it.
        """
        if self.flat not in self.opt.state:
            self.opt.state[self.flat] = {
                "step": torch.tensor(0.0),
                "exp_avg": torch.zeros_like(self.flat, memory_format=torch.preserve_format),
                "exp_avg_sq": torch.zeros_like(self.flat, memory_format=torch.preserve_format),
            }
        st = self.opt.state[self.flat]
        self._state = (st["exp_avg"], st["exp_avg_sq"], st["step"])

    def traced_step(self, grads: tuple[torch.Tensor, ...]) -> None:
        """Adam on the parameters from their gradients, in plain tensor ops that torch.compile traces.

        The same update as torch's single-tensor Adam (the fused kernel's maths, not its
        rounding). Each parameter is written in place, so the module sees the new values.
        """
        exp_avg, exp_avg_sq, steps = self._state  # type: ignore[misc]
        group = self.opt.param_groups[0]
        beta1, beta2 = group["betas"]
        lr, eps, decay = group["lr"], group["eps"], group["weight_decay"]
        grad = torch.cat([g.reshape(-1) for g in grads])
        pad = exp_avg.numel() - grad.numel()
        if pad:
            grad = torch.cat([grad, grad.new_zeros(pad)])
        with torch.no_grad():
            if decay:
                grad = grad + decay * self.flat
            steps.add_(1)
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            step_size = lr / (1 - beta1**steps)
            denom = (exp_avg_sq.sqrt() / (1 - beta2**steps).sqrt()).add_(eps)
            update = exp_avg / denom * step_size
            offset = 0
            for p in self.params:
                n = p.numel()
                p.sub_(update[offset : offset + n].view_as(p))
                offset += n


def apply_loss(opt: LeanAdam, loss: torch.Tensor) -> torch.Tensor:
    """One optimizer step on the sum of the members' losses ``loss`` (S,); returns them, detached.

    Members share no parameter, so the sum's gradient is each member's own. Inside a
    compiled step (:mod:`flock.learn.compile`) the gradients come from
    :func:`torch.autograd.grad` and Adam from :meth:`LeanAdam.traced_step`; eagerly,
    from ``backward`` and torch's fused Adam kernel.
    """
    if torch.compiler.is_compiling():
        opt.traced_step(torch.autograd.grad(loss.sum(), opt.params))
        return loss.detach()
    opt.zero_grad()
    loss.sum().backward()
    opt.step()
    return loss.detach()
