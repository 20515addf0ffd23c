r"""The plant's step where RK4 cannot resolve its Coulomb friction: friction taken implicitly.

The plant's friction law per joint is τ_f = −b v − F_c tanh(v / v_s). Near v = 0 its
Coulomb part is a damping of slope F_c / v_s: with the URDF's F_c = 1 N m and
v_s = 1e-3 rad/s that is 1000 N m s/rad, and on a joint of inertia J = 1.4e-4 kg m² (the
xArm's last joint) a mode of rate F_c / (v_s J) ≈ 7e6 1/s. RK4 with a step h is stable for
such a mode only if h λ ≤ 2.785 (:mod:`.stability`): resolving it would take thousands of
steps per millisecond, and with fewer the stages jump across v = 0 and the joint settles
on a velocity the physics does not have (the xArm's last joint was held at 0.34 rad/s
against a net torque of −2.4 N m, 1.8e4 rad/s² of acceleration).

So when h λ exceeds the automatic choice's target (λ the stiffest mode of
M(q)⁻¹ diag(b + F_c / v_s) over the joint-limit box, computed as the damping's: what RK4
sees near v = 0), the plant
takes a semi-implicit Euler step of length h with the whole joint friction implicit
(as MuJoCo's Euler integrator does with joint damping):

.. math::

    v^* = v + h\, \mathrm{ABA}(q, v, \tau + \tau_{ext}), \qquad
    M(q)\,(v^+ - v^*) = -h\,\big(b\, v^+ + F_c \tanh(v^+ / v_s)\big), \qquad
    q^+ = q \oplus h\, v^+ .

v⁺ is the minimiser of the strictly convex
½ (v − v*)ᵀ M (v − v*) + h Σ_i (½ b_i v_i² + F_c,i v_s,i log cosh(v_i / v_s,i)), so it is
unique, and a compiled Newton iteration finds it (Hessian M + h diag(b + F_c / v_s
sech²(v / v_s)); where its step would not lower the cost, the majorisation step of log
cosh). The step is stable for any h, and on a joint whose friction acts faster than h it
gives the quasi-static velocity (τ − F_c sign v) / b the physics has; q moves with v⁺, so
position and velocity stay consistent. It is first order in h (RK4 is fourth), at the
automatic substeps (the damping's: h λ_b ≤ 2, so h is of the order of the damping's time
J / b, or dt without damping): a joint whose damping acts on a time near h is off by some
per cent where it stops. A plant whose Coulomb friction RK4
resolves (every plant without it, or with a smooth enough one) keeps RK4, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pinocchio as pin

from .stability import AUTO_TARGET, plant_stiffness

#: Iterations before the step gives up (3 on average on the xArm and the Z1, 30 at most).
MAX_ITERATIONS = 500
#: Stop when the Newton step is below this share of 1 + |v| (per joint) [-].
TOLERANCE = 1e-13
#: What ``settings["plant_step"]`` says of each step.
RK4, IMPLICIT = "rk4", "semi-implicit euler, implicit joint friction"


def friction_rate(model: pin.Model, rows) -> float:
    """The stiffest mode of M(q)⁻¹ diag(b + F_c / v_s) over the joint-limit box [1/s].

    What RK4 sees near v = 0, where the Coulomb term's slope F_c / v_s adds to the damping;
    0 without Coulomb friction (then the damping alone, which the substeps resolve).
    """
    rows = np.asarray(rows, dtype=float)
    if not (rows[1] > 0).any():
        return 0.0
    return plant_stiffness(model, rows[0] + rows[1] / rows[2]).rate


class ImplicitFrictionStep:
    """One plant's semi-implicit step with implicit joint friction (see the module).

    Args:
        model: the plant.
        rows: (3, nv) its friction: viscous b [N m s/rad], Coulomb F_c [N m], smoothing
            v_s [rad/s] (N s/m, N, m/s on prismatic joints).
        h: the step [s].
        velocity_bound: |v| beyond this [rad/s] fails the step, as RK4's (the run's
            ``velocity_bound``; none by default).
    """

    def __init__(self, model: pin.Model, rows, h: float, velocity_bound: float = np.inf):
        self.model, self.data = model, model.createData()
        rows = np.asarray(rows, dtype=float)
        self.viscous, self.coulomb, self.smoothing = (rows[i].copy() for i in range(3))
        self.h = float(h)
        self.vector_space = model.nq == model.nv
        self.velocity_bound = float(velocity_bound)
        self.iterations = 0  # the most one step took (for tests and benchmarks)

    def __call__(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray):
        """One step from (q, v) under τ (everything but the friction) held over it.

        Updates v in place, and q too on vector-space models. Returns (q⁺, why): why is ""
        or, when the step failed (v is then left as it was), the reason.
        """
        h = self.h
        acc = pin.aba(self.model, self.data, q, v, tau, pin.Convention.WORLD)
        target = v + h * acc
        if not np.isfinite(target).all():
            return q, "the state or the torque is not finite"
        velocity, why = self._friction(pin.crba(self.model, self.data, q), target)
        if why:
            return q, why
        if not np.abs(velocity).max(initial=0.0) <= self.velocity_bound:
            return q, f"velocity beyond the velocity bound ({self.velocity_bound:g} rad/s)"
        v[:] = velocity
        if self.vector_space:
            q += h * velocity
            return q, ""
        return pin.integrate(self.model, q, h * velocity), ""

    def _friction(self, upper: np.ndarray, target: np.ndarray):
        """v⁺ = argmin ½ (v − v*)ᵀ M (v − v*) + h Φ(v), Φ the friction's potential.

        ``upper``: CRBA's M, its upper triangle filled (Pinocchio's own array, not kept).
        """
        x, iterations = _newton(upper, target, self.h * self.viscous, self.h * self.coulomb,
                                self.smoothing)
        if iterations < 0:
            return target, (f"the plant's implicit friction step did not converge in "
                            f"{MAX_ITERATIONS} Newton iterations")
        self.iterations = max(self.iterations, iterations)
        return x, ""


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _cost(mass, target, hb, hf, vs, x):
    d = x - target
    total = 0.5 * (d @ (mass @ d))
    for i in range(x.shape[0]):
        a = abs(x[i] / vs[i])
        total += 0.5 * hb[i] * x[i] * x[i] + hf[i] * vs[i] * (
            a + math.log1p(math.exp(-2.0 * a)) - math.log(2.0))
    return total


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _cholesky_solve(a, b):
    """X with A x = b for a symmetric positive definite A (the step's Hessian), in place."""
    n = b.shape[0]
    for j in range(n):  # A = L Lᵀ, L in the lower triangle of a
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        a[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t / a[j, j]
    x = b.copy()
    for i in range(n):  # L y = b
        for k in range(i):
            x[i] -= a[i, k] * x[k]
        x[i] /= a[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        for k in range(i + 1, n):
            x[i] -= a[k, i] * x[k]
        x[i] /= a[i, i]
    return x


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _newton(upper, target, hb, hf, vs):
    """Newton on the step's convex cost, with a majorisation step where Newton's overshoots.

    Returns (v⁺, iterations), iterations −1 if it did not converge. Converged: the full
    Newton step below :data:`TOLERANCE` of 1 + |v|. A Newton step that does not lower the
    cost (from a saturated tanh it jumps across v = 0) is replaced by the majorisation step
    of log cosh, whose curvature tanh(x) / x bounds it from above: that step always lowers
    the cost, so the iteration cannot stall.
    """
    n = target.shape[0]
    mass = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            mass[i, j] = mass[j, i] = upper[i, j]
    x = target.copy()
    value = _cost(mass, target, hb, hf, vs, x)
    for iteration in range(1, MAX_ITERATIONS + 1):
        t = np.tanh(x / vs)
        gradient = mass @ (x - target) + hb * x + hf * t
        hessian = mass.copy()
        for i in range(n):
            hessian[i, i] += hb[i] + hf[i] / vs[i] * (1.0 - t[i] * t[i])
        step = _cholesky_solve(hessian, -gradient)
        if np.all(np.abs(step) <= TOLERANCE * (1.0 + np.abs(x))):
            return x + step, iteration
        trial = x + step
        trial_value = _cost(mass, target, hb, hf, vs, trial)
        if not trial_value <= value + 1e-4 * (gradient @ step):
            majorant = mass.copy()  # curvature of h F_c v_s log cosh(x / v_s): tanh / x
            for i in range(n):
                u = x[i] / vs[i]
                curvature = 1.0 / vs[i] if abs(u) < 1e-8 else t[i] / x[i]
                majorant[i, i] += hb[i] + hf[i] * curvature
            trial = _cholesky_solve(majorant, mass @ target)
            trial_value = _cost(mass, target, hb, hf, vs, trial)
        x, value = trial, trial_value
    return x, -1


def implicit_friction_step(model: pin.Model, rows, h: float,
                           velocity_bound: float = np.inf) -> ImplicitFrictionStep | None:
    """The implicit step for friction ``rows`` (viscous, Coulomb, smoothing) at step h, or None.

    None when the plant has no Coulomb friction or RK4 resolves it with the damping near
    v = 0: h λ ≤ 2 (:func:`friction_rate`; :data:`~.stability.AUTO_TARGET`, the margin the
    automatic substeps keep).
    """
    if not h * friction_rate(model, rows) > AUTO_TARGET:
        return None
    return ImplicitFrictionStep(model, rows, h, velocity_bound)
