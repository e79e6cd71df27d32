"""Second-order neuro-sliding-mode control (the paper's Theorem 1), model-free.

    Δq = q ⊖ q_d, Δq̇ = q̇ − q̇_d
    S   = Δq̇ + α Δq                                  (11)
    S_d = S(t0) e^{−k (t − t0)},  Ṡ_d = −k S_d          (12)
    S_q = S − S_d                                     (10)
    q̇_r = q̇_d − α Δq + S_d − K_i σ,  σ = ∫ sign(S_q)   (9)
    S_r = q̇ − q̇_r = S_q + K_i σ                       (8), (13)
    q̈_cont = q̈_d − α Δq̇ − α̇ Δq + Ṡ_d − K_i tanh(λ S_q)   (16; α̇ = 0 without the TBG)
    τ = −K_d S_r + Xᵀ Ŵ                               (26)
    dŴ/dt = −Γ X S_rᵀ                                 (28)

The law never reads H, C, g or the regressor: the model handed to ``reset`` serves only its
size n and the manifold operations (⊖ for continuous joints). The Adaline's input vector X
is one of the named sets below, sized from n at reset. With ``tbg_time`` > 0, α becomes the
time base generator's α(t) (finite-time convergence by t_g; docs/method.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from nsmc.control.adaline import Adaline
from nsmc.control.controller import Controller, RefSample, gain
from nsmc.control.tbg import TimeBaseGenerator
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot

#: stands for a block of X left out of the input set (never concatenated)
_NO_BLOCK = np.zeros(0)

#: Named Adaline input sets and the blocks of n values each is made of.
INPUT_SETS = {
    "eq24": ("q", "v", "v_r", "a_cont"),  # the paper's eq. (24), 4n inputs
    "reference": ("v_r", "a_cont"),  # 2n: nominal reference and its continuous derivative
    "state": ("q", "v"),  # 2n: the measured state
    # 3n: the default pair and v_r, which carries q̇_d (a damping load D q̇_d is linear in it)
    "q+v_r+a_cont": ("q", "v_r", "a_cont"),
    # the other four pairings of two of eq. (24)'s blocks (2n each), for the ablation
    "q+v_r": ("q", "v_r"),
    "q+a_cont": ("q", "a_cont"),
    "v+v_r": ("v", "v_r"),
    "v+a_cont": ("v", "a_cont"),
}


@dataclasses.dataclass(frozen=True)
class NeuroSlidingModeParams:
    """Gains (Table 1 names) and options.

    kd: K_d [N m s/rad]; alpha: α [1/s] (α0 with the TBG); ki: K_i [1/s];
    gamma: Adaline learning rate Γ (one value, or one per neuron = per DOF);
    k: decay of S_d [1/s]; lam: λ of tanh(λ S_q) [s/rad];
    inputs: Adaline input set, a name of INPUT_SETS (default 'q+a_cont' = [q, q̈_cont], 2n:
        the pairing the ablation of docs/method.md chose; 'eq24' is the paper's 4n set);
        bias: add a constant input 1 (default on: 2n + 1 inputs, docs/method.md says why);
    friction_inputs: add n inputs tanh(q̇_r,j / friction_velocity), so the linear Adaline can
        learn dry friction (a torque F_j sign(q̇_j), which no linear function of the paper's
        inputs represents); off by default, as in the paper;
    friction_velocity: the speed scale of those inputs [rad/s]; wider than the plant's own
        smoothing, which made light wrists chatter (docs/robots.md);
    friction_gamma: per neuron j, the learning rate Γ_f,j of its weights on the friction inputs,
        in place of Γ_j: dry friction is a load that the velocity loop must carry on its own time
        scale, not the whole Adaline's (the gain rule sets Γ_f,j = K_d,j / t_L where the URDF
        declares friction, docs/method.md); 0 (the default) keeps Γ_j;
    v_r_gamma: per neuron j, the learning rate Γ_v,j of its weights on the v_r inputs (input
        sets with v_r), in place of Γ_j: v_r carries q̇_d, so those weights learn a damping load
        D q̇_d, which no linear function of [q, q̈_cont] represents; the gain rule sets it where
        the URDF declares damping that matters, with the input set 'q+v_r+a_cont'
        (docs/method.md); 0 (the default) keeps Γ_j;
    q_gamma: per neuron j, the learning rate Γ_q,j of its weights on the q inputs and the bias
        (input sets with q), in place of Γ_j: those weights carry the posture's load (gravity
        and whatever varies with q alone), whose inputs are small beside q̈_cont's, so sized on
        the whole X² they learn far slower than their own loop allows; the gain rule sets it
        (docs/method.md, "The posture weights"); 0 (the default) keeps Γ_j;
    a_cont_rate: per DOF k, a factor on the learning rate of every neuron's weight on the input
        q̈_cont,k (where the input set has q̈_cont): 1 (the default) keeps Γ_j; 0 keeps those
        weights at their start, 0. q̈_cont,k carries −α Δq̇_k, so those weights are velocity
        feedback of joint k; where k's damping settles its velocity within a period, learning it
        takes the sampled loop past its bound (the gain rule sets 0 there, docs/method.md);
    tbg_time: t_g [s] (0: Theorem 1, constant α); tbg_delta: δ; alpha_floor: α_c [1/s];
    anti_windup: while joint j's command is at or beyond its torque limit, hold σ_j and
        neuron j's weights (the saturated plant does not respond to τ_j, so learning from
        S_r,j then teaches the Adaline the wrong thing); off by default, as in the paper;
    tau_max: the torque limits [N m] anti-windup uses (0: the effort limits of the model
        given to reset, i.e. the URDF's);
    leakage: σ-modification σ [1/s] of the Adaline's law, dŴ/dt = −Γ X S_rᵀ − σ Ŵ: bounds the
        weights' drift when noise in X and S_r correlates (finite-difference velocities);
        0, the paper's law, by default;
    velocity_filter: per DOF, the cutoff f_v [Hz] of a first-order low-pass the law puts on the
        measured velocity before it uses it, v_f ← v_f + (1 − e^{−2π f_v T})(q̇ − v_f) from the
        first reading on; 0 (the default) uses q̇ as measured. The gain rule sets it where the
        measurement chain it is told about (encoder quantum, velocity filter, delay) would make
        K_d's answer to the quantisation noise chatter, and counts its lag (docs/method.md);
    inertia_scaling: multiply kd and gamma per DOF by H_jj(q0) of the model given to reset
        (a gain rule for robots other than the paper's: reads the diagonal of a nominal H
        once, at the start; off by default, which keeps the law wholly model-free).
    """

    kd: float | tuple[float, ...] = gain(30.0)
    alpha: float | tuple[float, ...] = gain(5.0)
    ki: float | tuple[float, ...] = gain(0.01)
    k: float | tuple[float, ...] = gain(20.0)
    lam: float | tuple[float, ...] = gain(50.0)
    alpha_floor: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")
    gamma: float | tuple[float, ...] = gain(10.0)
    inputs: str = "q+a_cont"
    bias: bool = True
    friction_inputs: bool = False
    friction_velocity: float = 0.1
    friction_gamma: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")
    v_r_gamma: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")
    q_gamma: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")
    a_cont_rate: float | tuple[float, ...] = gain(1.0, minimum="nonnegative")
    tbg_time: float = 0.0
    tbg_delta: float = 1e-3
    inertia_scaling: bool = False
    anti_windup: bool = False
    leakage: float = 0.0
    tau_max: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")
    velocity_filter: float | tuple[float, ...] = gain(0.0, minimum="nonnegative")


class NeuroSlidingMode(Controller):
    """τ = −K_d S_r + Xᵀ Ŵ with an online Adaline and a second-order sliding surface."""

    name = "neuro_sliding_mode"
    Params = NeuroSlidingModeParams
    # S_d(t0) = S(t0) (12), σ(t0) = 0 and Ŵ(t0) = 0: τ(t0) = 0 whatever the start error
    feeds_back_start_error = False

    @classmethod
    def matched_gains(cls, alpha, omega, inertia):
        # With the Adaline exact, H Ṡ_r = −K_d S_r and S_r → 0 gives Δq̇ = −α Δq.
        return {"alpha": alpha, "kd": omega * inertia}

    def _reset(self, robot: Robot, t0: float, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> None:
        p = self.params
        if p.inputs not in INPUT_SETS:
            raise BadParameter(f"controller '{self.name}': unknown input set '{p.inputs}'; choose from {', '.join(INPUT_SETS)}")
        if not (np.isfinite(p.leakage) and p.leakage >= 0):
            raise BadParameter(f"controller '{self.name}': leakage must be >= 0 [1/s] (0: the paper's law), got {p.leakage}")
        if p.tbg_time < 0:
            raise BadParameter(f"controller '{self.name}': tbg_time must be >= 0 (0 turns the TBG off), got {p.tbg_time}")
        n = robot.n
        self.model = robot.model
        self.origin = pin.neutral(robot.model)
        g = self.gains
        self.kd, self.ki, self.k, self.lam, self.alpha = g["kd"], g["ki"], g["k"], g["lam"], g["alpha"]
        gamma = g["gamma"]
        if p.inertia_scaling:
            H_diag = np.diag(pin.crba(robot.model, robot.model.createData(), q0))
            self.kd, gamma = self.kd * H_diag, gamma * H_diag
        self.tbg = TimeBaseGenerator(p.tbg_time, g["alpha"], g["alpha_floor"], p.tbg_delta, t0) if p.tbg_time > 0 else None
        self.blocks = INPUT_SETS[p.inputs]
        # Sign-flipped gains, once: (−k)·x is what −k * x computes, one array operation less
        # per use (compute runs 1000 times per simulated second).
        self.neg_k, self.neg_kd = -self.k, -self.kd
        self._block_index = tuple(("q", "v", "v_r", "a_cont").index(b) for b in self.blocks)
        self._bias = (np.ones(1),) if p.bias else ()
        if p.friction_inputs and not (np.isfinite(p.friction_velocity) and p.friction_velocity > 0):
            raise BadParameter(f"controller '{self.name}': friction_velocity must be > 0 [rad/s], got {p.friction_velocity}")
        self.friction_velocity = p.friction_velocity if p.friction_inputs else None
        extra = int(p.bias) + (n if p.friction_inputs else 0)
        self._eq24_only = self._block_index == (0, 1, 2, 3) and not extra
        self.adaline = Adaline(len(self.blocks) * n + extra, n, gamma)
        rates, self.input_factors = self._learning_rates(n, g, p.friction_inputs)
        if rates is not None:
            self.adaline.gamma = rates
        self.sigma = np.zeros(n)
        self.leakage = p.leakage
        self.tau_max = np.where(g["tau_max"] > 0, g["tau_max"], robot.effort_limit) if p.anti_windup else None
        self.t0 = t0
        # the law's own velocity filter: its cutoff per DOF (0: off) and its state, set at the first reading
        self.velocity_cutoff = g["velocity_filter"] if np.any(g["velocity_filter"] > 0) else None
        self.v_filtered: np.ndarray | None = None
        alpha, _ = self._alpha(t0)
        self.S0 = (v0 - ref0.v) + alpha * pin.difference(self.model, ref0.q, q0)  # S(t0), eq. (12)
        self._pending: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None

    def _learning_rates(self, n: int, g: dict, friction_inputs: bool) -> tuple[np.ndarray | None, np.ndarray]:
        """One rate per weight where some inputs learn at a rate of their own (None where none
        does), and per input of X the factor its weights carry into Γ_j's input size.

        Neuron j's weights on the n friction inputs learn at Γ_f,j (all of them: a joint's velocity
        loop also feels the others' friction through H⁻¹), on the v_r inputs at Γ_v,j (a loop of
        their own: factor 0 where every neuron has one), and every neuron's weight on q̈_cont,k at
        a_cont_rate_k Γ_j (factor a_cont_rate_k); every other weight at Γ_j."""
        rates = np.broadcast_to(self.adaline.gamma, self.adaline.shape).copy()
        factors = np.ones(rates.shape[0])
        block = {name: slice(i * n, (i + 1) * n) for i, name in enumerate(self.blocks)}
        own = False
        if friction_inputs and np.any(g["friction_gamma"] > 0):
            rows = slice(len(self.blocks) * n, (len(self.blocks) + 1) * n)
            rates[rows] = np.where(g["friction_gamma"] > 0, g["friction_gamma"], rates[rows])
            own = True
        if "v_r" in block and np.any(g["v_r_gamma"] > 0):
            rows = block["v_r"]
            rates[rows] = np.where(g["v_r_gamma"] > 0, g["v_r_gamma"], rates[rows])
            factors[rows] = 0.0 if np.all(g["v_r_gamma"] > 0) else 1.0
            own = True
        # the posture weights: the q block and the bias (the last row, where there is one)
        posture = [
            *(range(block["q"].start, block["q"].stop) if "q" in block else ()),
            *([rates.shape[0] - 1] if self.params.bias else []),
        ]
        if posture and np.any(g["q_gamma"] > 0):
            rates[posture] = np.where(g["q_gamma"] > 0, g["q_gamma"], rates[posture])
            factors[posture] = 0.0 if np.all(g["q_gamma"] > 0) else 1.0
            own = True
        if "a_cont" in block and np.any(g["a_cont_rate"] != 1.0):
            rows = block["a_cont"]
            rates[rows] *= g["a_cont_rate"][:, None]
            factors[rows] = g["a_cont_rate"]
            own = True
        return (rates if own else None), factors

    def has_posture_inputs(self) -> bool:
        """Whether X holds posture inputs, the q block or the bias, which ``q_gamma`` rates."""
        return self.params.bias or "q" in INPUT_SETS[self.params.inputs]

    def describe(self) -> dict:
        """Parameters plus the Adaline's (p, n), fixed at reset from n and the input set."""
        adaline = getattr(self, "adaline", None)
        return {**super().describe(), **({"adaline_shape": list(adaline.shape)} if adaline else {})}

    def _alpha(self, t: float) -> tuple[np.ndarray, np.ndarray | float]:
        if self.tbg is None:
            return self.alpha, 0.0
        return self.tbg.alpha(t)

    def inputs(self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_cont: np.ndarray) -> np.ndarray:
        """The Adaline's input vector X for the chosen set (q in tangent coordinates)."""
        if self._eq24_only:  # eq. (24)'s set without extras: no list to build
            return np.concatenate((pin.difference(self.model, self.origin, q), v, v_r, a_cont))
        q_t = pin.difference(self.model, self.origin, q) if "q" in self.blocks else _NO_BLOCK
        values = (q_t, v, v_r, a_cont)
        friction = [np.tanh(v_r / self.friction_velocity)] if self.friction_velocity is not None else []
        return np.concatenate([values[i] for i in self._block_index] + friction + list(self._bias))

    def first_input(self, robot: Robot, q0: np.ndarray, v0: np.ndarray, ref0: RefSample) -> np.ndarray:
        """X at t₀ for a run from (q0, v0): reset and one step of the law, as the loop would.

        The largest X of a run off the reference is here, where Ṡ_d = −k S(t₀) is largest;
        the auto-gain rule sizes Γ from it (``nsmc.control.auto_gains``). Leaves the law reset.
        """
        self.reset(robot, 0.0, q0, v0, ref0)
        self.compute(0.0, q0, v0, ref0)
        assert self._pending is not None  # compute() leaves the step's (t, sign S_q, X, S_r) pending
        x = self._pending[2].copy()
        self.reset(robot, 0.0, q0, v0, ref0)
        return x

    def compute(self, t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
        if self.velocity_cutoff is not None:
            v = self._filtered(t, v)
        self._advance(t)
        alpha, dalpha = self._alpha(t)
        dq = pin.difference(self.model, ref.q, q)
        dv = v - ref.v
        alpha_dq = alpha * dq
        S = dv + alpha_dq  # (11)
        S_d = self.S0 * np.exp(self.neg_k * (t - self.t0))  # (12)
        dS_d = self.neg_k * S_d
        S_q = S - S_d  # (10)
        v_r = ref.v - alpha_dq + S_d - self.ki * self.sigma  # (9)
        S_r = v - v_r  # (8) = S_q + K_i σ (13)
        a_cont = ref.a - alpha * dv  # (16), term by term
        if self.tbg is not None:  # α̇ = 0 without the TBG: the term is skipped, not computed as 0
            a_cont = a_cont - dalpha * dq
        a_cont = a_cont + dS_d - self.ki * np.tanh(self.lam * S_q)
        x = self.inputs(q, v, v_r, a_cont)
        tau = self.neg_kd * S_r + self.adaline.output(x)  # (26)
        sign_Sq = np.sign(S_q)
        if self.tau_max is not None:  # anti-windup: hold σ_j and neuron j while τ_j saturates
            saturated = np.abs(tau) >= self.tau_max
            sign_Sq, S_r = np.where(saturated, 0.0, sign_Sq), np.where(saturated, 0.0, S_r)
        self._pending = (t, sign_Sq, x, S_r)
        return tau

    def _filtered(self, t: float, v: np.ndarray) -> np.ndarray:
        """The measured velocity through the law's first-order low-pass (exact at the period that
        just ended; a DOF with cutoff 0 passes as measured)."""
        cutoff = self.velocity_cutoff
        assert cutoff is not None  # compute() calls it only with a filter
        if self.v_filtered is None or self._pending is None:
            self.v_filtered = np.array(v, dtype=float)
        else:
            blend = np.where(cutoff > 0, 1.0 - np.exp(-2 * np.pi * cutoff * (t - self._pending[0])), 1.0)
            self.v_filtered = self.v_filtered + blend * (v - self.v_filtered)
        return self.v_filtered

    def _advance(self, t: float) -> None:
        """Forward Euler over the period that just ended: σ += T sign(S_q), Ŵ −= T Γ X S_rᵀ (28)
        (with leakage σ_l, Ŵ −= T σ_l Ŵ first)."""
        if self._pending is None:
            return
        t_prev, sign_Sq, x, S_r = self._pending
        dt = t - t_prev
        self.sigma += dt * sign_Sq
        self.adaline.update(x, S_r, dt, self.leakage)
        self._pending = None
