"""Gains from the model: α, ω and, for the NSMC, Γ_j and K_i, for any robot and control period.

The rule reads the nominal model once, before the run (H(q_d(0)), the URDF's damping), and
then hands every law its matched gains (``Controller.matched_gains``): the NSMC stays
model-free in the loop.

**The velocity loop.** With the matched K_d = diag(ω H_jj) the coupled loop H Ṡ_r = −K_d S_r
runs at rates up to ρ = λ_max(H⁻¹ K_d) = ω λ_max(H⁻¹ diag H); sampled at T it was stable up
to ρT ≈ 0.9 on every arm measured. The rule takes ω = ρT* / (T λ_max(H⁻¹ diag H)) with
ρT* = ``RHO_T``, well inside that, and α = ω / ``POLE_RATIO`` (the two poles apart, as in the
shipped files: α = 5, ω = 35). A joint whose URDF damping D_j exceeds the velocity loop's
gain keeps K_d,j ≥ D_j / 2 (the xArm7's light wrist).

**A damped joint's position pole.** On a joint whose URDF declares damping D_j the velocity
loop is K_d,j + D_j, not K_d,j alone, and D_j acts on the true velocity, without the chain's lag.
The position error's pole keeps its place against that whole loop: α_j = α (K_d,j + D_j/m)/K_d,j
(``damped_alpha``), so that the position stiffness K_d,j α_j is what an undamped joint with the
velocity gain K_d,j + D_j/m gets, and the position loop's crossover, about K_d,j α_j/(K_d,j + D_j)
on a damped joint, stays at or below the undamped α, well inside the lagged velocity loop. m =
``DECLARED_LOSS_MARGIN`` (1.5): the URDF's damping is a bound, and a plant with D_j/m still
keeps the crossover below α (more damping only lowers it). Where D_j = 0, α_j = α. Without it
the xArm7's wrist (K_d,6 at its floor D/2 = 1, D = 2 N m s/rad) kept the shared α, 7.3 under the
realistic preset, and its error 1.83e-3 rad; with it α_6 = 7.3 × 2.33 and 1.14e-3 rad (docs/robots.md).

**The effort limits.** A law that feeds the whole start error back at t₀ (every law but the
NSMC, whose S_d(t₀) = S(t₀), eq. 12, makes its start torque zero) commands at t₀, with the
matched poles, τ(t₀) = H(αω Δq₀ + (α + ω) Δq̇₀) + τ_ref(t₀), τ_ref = H q̈_d + C q̇_d + g. Where
that exceeds a joint's effort limit, the law starts saturated: a loop at 14× its limit diverged
(computed torque on the Bravo7, 9 N m joints). For such laws the rule scales α and ω down
together, by the largest s ≤ 1 with |H(s²αω Δq₀ + s(α + ω) Δq̇₀)|_j ≤ τ_lim,j − |τ_ref,j| on
every joint whose limit is finite (``effort_scale``); a joint whose reference alone needs more
than its limit is left out (no gain can help it).

**The Adaline at the effort limit.** The NSMC starts at τ = 0 (eq. 12) whatever its load, so
the load τ_ref,j pulls the joint off until the loop has built it; the loop then stops the motion
the load started with a torque beyond the load. The loop carries the load through integral
actions (the Adaline, the sign integral): the torque u answering a load step d through
K_d + K_I/s on the joint's 1/(H s) is u/d = (K_d s + K_I)/(H s² + K_d s + K_I), whose peak lies
below 2 for every K_d, K_I > 0 (2 in the undamped limit). A joint whose reference load stays
below half its effort limit therefore never reaches the limit on its own start; beyond half it
can (the falcon Bravo7's joint 2, 7 of 9 N m: commands up to 445 N m in its first 0.4 s). There
(28), the gradient of S_r through τ = Xᵀ Ŵ, must hold: where the plant clips τ_j the applied
torque does not move with Ŵ_j (∂τ_applied,j/∂Ŵ_j = 0), and what neuron j and σ_j learn is a
torque never applied, unlearned afterwards only as fast as the reference excites each weight
(the falcon's joint 2 kept a 0.1–0.6 Hz error of 1.8e-3 rad for 12 s; with the hold 4.8e-5 rad).
The rule turns the law's ``anti_windup`` on where some joint's reference load exceeds
``HOLD_LOAD_SHARE`` = ½ of its effort limit (``load_share``). Not below: a brief saturation of a
light arm's start transient (the 3-joint test file's first 46 steps, at 2 % load) needs no hold,
and holding there changed which of its marginal wrist's ripples grew (8 → 26 % above 25 Hz).

**The Adaline's learning rate (eq. 28 sampled at T).** Per joint, decoupled, with the
Adaline's torque u_j = Xᵀ Ŵ_j: S_{k+1} = (1 − a) S_k + (T/H_jj) u_k and
u_{k+1} = u_k − T Γ_j |X_k|² S_k, two dimensionless loop gains a = K_d,j T / H_jj and
b = Γ_j |X|² T² / H_jj. The characteristic polynomial λ² − (2 − a) λ + 1 − a + b is Schur
stable (Jury) iff b < a and a < 2 + b/2: the learning rate must satisfy
Γ_j |X|² T < K_d,j. The rule sets Γ_j = c K_d,j / (T X²) with the safety factor
c = ``GAMMA_MARGIN`` and X² the largest |X|² the reference produces: along q_d, q̇_d, q̈_d
and at the first sample, where Ṡ_d = −k S(t₀) is largest (the start offset).

**The sign integral's gain K_i.** The sampled relay alone gives no bound: per joint, with
s = S_q, z = K_i σ − z* (z* = the residual the sign integral carries) and a = K_d,j T / H_jj,
s_{k+1} = (1 − a) s_k − a z_k, z_{k+1} = z_k + K_i T sign(s_k) (σ advances after τ_k, eq. 9);
divided by K_i T it is the same map for every K_i, so its ripple grows as K_i T (the ripple
rule, ``sign_gain``) and its stability does not depend on K_i. The bound comes from eq. 16's
continuous stand-in of the relay, −K_i tanh(λ S_q) in q̈_cont: where the Adaline carries
H q̈_cont (eq. 26) the torque holds −H K_i tanh(λ S_q), near S_q = 0 a second velocity-loop
gain H_jj K_i,j λ_j beside K_d,j = ω H_jj, coupled through H⁻¹ like it; its sampled rate is
T λ_max(H⁻¹ diag(K_i λ H_jj)) ≤ max_j K_i,j λ_j T κ, κ = λ_max(H⁻¹ diag H). The rule keeps
K_i,j λ_j T κ ≤ ``sign_loop_bound`` = min(``SIGN_LOOP_MAX``, ``SIGN_LOOP_SHARE`` ρT)
(``sign_gain_bound``): at most half the velocity loop's own rate, so that under a lag it slows
with that loop, and never above 0.125 of the period's rate, well inside the ρT headroom (0.9 − 0.5)
because the Adaline's weights on q̈_cont drift above H_jj. Measured at the bound (docs/robots.md):
runs diverged from 0.30 (the double pendulum) and chattered at 0.25 (example-robot-data's Romeo
arm, 19–48 % of three joints' torque power above 25 Hz, where the rule's K_i sat at 0.25 on its
joints 4–6); at 0.125 the Romeo arm tracks at 8.7e-4 rad, `ok`, and the other arms of the robot
table move by at most 2× and stay within the floors. Under the realistic preset's lag the share
binds (ρT 0.12–0.24: 0.06–0.12) and nothing changes there: halving it cost the Panda's tracking
2.8 → 4.9e-3 rad and the UR5's 1.2 → 1.4e-3 without its chattering being the sign loop's.

**The ripple through the coupling.** A joint's torque also ripples with the other joints' steps:
a step δ_k = K_d,k K_i,k T of τ_k held for one period moves every velocity by T H⁻¹ e_k δ_k,
which joint j's velocity loop answers, the next period, with a torque step
K_d,j T (H⁻¹)_jk δ_k. The one-period estimate of joint j's coupled ripple is therefore
c_j = Σ_{k≠j} C_jk δ_k with C_jk = K_d,j T |(H⁻¹)_jk| (``coupled_ripple``, nominal H at q_d(0)).
On the dev arms c_j/δ_j is at most 1.41 (the Panda's wrist); on a light wrist beside heavy
joints it is larger (the Bravo7's joint 6: 9.6), and there the coupled steps, not its own, make
it chatter. The rule keeps each joint's total ripple δ_j + c_j ≤ (1 + ``COUPLED_RIPPLE_MAX``) δ_j
by lowering, by one factor per joint over the limit, the steps of the joints that reach it
(``limit_coupled_ripple``); with the dev arms' largest ratio under the limit it changes no K_i
there.

**Dry friction: the friction weights' learning rate.** A joint whose URDF declares dry friction
F_j carries a load F_j sign(q̇_j) that no linear function of the Adaline's other inputs
represents; the NSMC then gets n inputs φ_k = tanh(q̇_r,k / v_f), and neuron j's weights on them
learn at a rate of their own, Γ_f,j = K_d,j / t_L (``friction_learning_rate``). Why K_d,j / t_L:
with the velocity loop H Ṡ_r = −K_d S_r + u_f − d (d the friction) and the weights' law
(28) on φ, the friction torque u_f = Ŵ_fᵀ φ moves as u̇_f = −|φ|² diag(Γ_f) S_r
= −(|φ|²/t_L) K_d S_r: an integral action proportional to K_d, so the coupled loop splits into
the same modes as the velocity loop, one per eigenvalue μ of H⁻¹ K_d:
s² + μ s + μ |φ|²/t_L = 0. Where μ ≫ |φ|²/t_L the friction torque follows the load with the
time constant t_L/|φ|² (|φ|² ≤ n, n when every joint moves). Sampled at T (forward Euler, the
Γ derivation above with a = μT, b = μT·β, β = T|φ|²/t_L): λ² − (2 − a)λ + 1 − a + aβ is Schur
stable iff β < 1 and a(1 − β/2) < 2, so **sampling bounds t_L > nT**. The **velocity-loop rate
bounds it too**: the fastest mode, μ = ρ = ``RHO_T``/T, has the damping ratio
ζ = ½ √(ρ t_L / n); the rule takes ζ = 1/√2 there (``FRICTION_RATE_SHARE`` = ½: the friction
loop's fastest rate n/t_L is half the velocity loop's), t_L = 2n/ρ = 2nT/``RHO_T`` (4nT: 28 ms
for a 7-joint arm at T = 1 ms), β ≤ ``RHO_T``/2 = 0.25, well inside the sampling bound. Slower
modes are less damped (ζ ∝ √μ), which the joints' own damping helps. The rule reads the URDF's
friction only to choose the joints (a bound: no magnitude enters Γ_f); docs/robots.md
has the measured plateau (t_L 10–100 ms) and the runs with 1.5× the declared losses.
**Where the friction matters.** Γ_f does not scale with F_j, so on a joint whose friction is a
sliver of its load the friction weights' own wander at that rate is the largest torque they add:
robosuite's UR5e (F = 0.01 N m on every joint, 35 N m on the shoulder) chattered with them (35 %
of joint 2's power above 25 Hz, a 0.8 N m ripple, 8.1e-5 rad) and tracked with them on its wrist
alone (F/τ = 77 there: 4.1e-6 rad, 0.6 %). The rule gives friction weights of their own only to
the joints whose F_j is at least ``FRICTION_LOAD_SHARE`` (2 %) of the largest |τ_ref,j| along the
reference (``significant_friction``); the arms it was derived on sit well above it (xArm7, Z1,
Tiago, Talos: 5.6 % and more on every joint), the UR5e's heavy joints well below (0.03–1.4 %).

**Damping: the v_r weights.** A joint whose URDF damping D_j carries a load D_j max|q̇_d,j| of at
least ``DAMPING_LOAD_SHARE`` (½) of its largest reference torque (``significant_damping``) carries a
torque that no linear function of the default inputs [q, q̈_cont] represents: q̈_cont holds q̇_d
only as −α Δq̇, velocity feedback. The rule then gives the NSMC the paper's v_r block as well
(input set ``q+v_r+a_cont``): v_r = q̇_d − α Δq + S_d − K_i σ carries q̇_d, and D q̇_d is linear in
it. Its weights learn at a rate of their own, Γ_v,j = ``DAMPING_RATE_SHARE`` (K_d,j + D_j)/(T V²)
(``damping_learning_rate``): the Γ derivation above with the joint's damping in the velocity loop
(a = (K_d,j + D_j) T / H_jj) and V² the largest |v_r|² of the run, along the reference (q̇_d) and
along the law's ideal start transient (v_r = q̇ while S_r = 0: ``damping_input_size``), at a
quarter of the bound because, unlike X², V² is not inflated by the start. The Adaline's own Γ_j,
sized on the start's q̈_cont, would learn them a thousand times slower (the manipulator of
dm_control, every joint damped: 1.9e-2 rad with that Γ, 8.9e-4 with Γ_v). Why half: where the
damping is a small share of the load the weights cost more than they carry (σ, which v_r holds,
is not in V²): at 2 % the continuous double pendulum (5 and 8 %) went from 1.15e-3 to 2.84e-3 rad,
the double pendulum (19 and 42 %) from 6.6e-6 to 1.4e-5; the arms that gain sit at 50 % and far
beyond (iCub's arm 50–290 %, the manipulator 130–8000 %, the kitchen Franka 70–4300 %). Not beside
the friction weights: both are integral loops of their own on one S_r, and the friction loop is
designed alone (damping ratio 1/√2); together they made the Z1's first second chatter (joints 2
and 4: 6 % of τ's power above 25 Hz without the damping weights, 10 % with them at a tenth of the
bound, 15 % at a quarter), for 5.3e-4 rad against 8.0e-4 over the whole run: where the URDF
declares friction that matters, the friction weights keep the loop. Under a delay the damping
loop shares the delayed bound with the Adaline's (``DELAYED_LEARNING_SHARE``), as the friction
loop does. With the damping weights the law holds its learning while a joint's torque is at its
limit (``anti_windup``, "The Adaline at the effort limit"), whatever the load's share: gymnasium's
pusher saturates for its first second, its v_r weights learned there what the plant never applied
and unlearned it only as fast as q̇_d excites them (2.5e-3 rad over the window, the default inputs
1.2e-4); with the hold 2.3e-7 rad.

**Joints their damping holds.** On a joint whose URDF damping dominates its inertia over one
period (D_j T / H_jj ≥ ``DAMPING_DOMINATED`` = 1: the fingers of MuJoCo's grippers, 5 to 60, and
the xArm7's and Z1's light wrists, 14 and 1.3), a torque held for a period moves the velocity to
τ/D_j, not by τT/H_jj: the sampled velocity loop's map is −K/D_j, stable for a velocity gain K
below D_j only (the rule's K_d = D_j/2 sits at half of it). The Adaline's input q̈_cont,k carries
−α Δq̇_k, so every weight on it is a velocity feedback of joint k; fitting the damping load
D_k q̇_d,k, which no other input of [q, q̈_cont] represents, the Adaline grows those weights until
K_d + α W passes D (measured on robosuite's Jaco fingers: their cross weights drift until the
per-period map's spectral radius passes 1, divergence in 67 ms at the rule's Γ, in 9 s at Γ/100).
The rule keeps every weight on a damping-dominated joint's q̈_cont at 0 (``a_cont_rate`` 0 there):
the damping is the velocity loop such a joint has, and Γ_j is sized on the inputs that learn
(``largest_input``'s factors). Measured (docs/robots.md): robosuite's Jaco gripper tracks at
1.75e-6 rad (it diverged in 67 ms), dm_control's manipulator stops diverging; the xArm7 moves
from 5.51e-4 to 5.41e-4 rad, the Z1 from 8.61e-4 to 7.99e-4.

**The cross paths of the velocity weights.** Every neuron j has a weight on q̈_cont,k, which
carries −α Δq̇_k: a velocity feedback of joint k through joint j's torque, which reaches joint k's
acceleration through (H⁻¹)_kj. Γ_j's bound is that of joint j's own loop; with Γ_j ∝ K_d,j ∝ H_jj,
the paths through every neuron together learn joint k's velocity feedback κ_k = Σ_j |(H⁻¹)_kj| H_jj
/ ((H⁻¹)_kk H_kk) ≥ 1 times as fast as its own neuron alone. κ_k is 1 on a decoupled arm and
grows where a light wrist hangs under heavy links: 1.2–2.2 on the UR5, at most 6–9 on the Panda,
Kinova, xArm7, iCub and Talos, 30 on the wrist of rtb-data's KUKA KR5 (H_jj from 2.7 down to
3e-5 kg m², no effort limits), where the NSMC diverged within 11 ms. The rule slows every
neuron's weights on q̈_cont,k by min(1, ``CROSS_PATH_CAP``/κ_k) (``cross_path_share``, at q_d(0),
on ``a_cont_rate``), after Γ_j is sized: its X² counts those inputs whole (their cross paths carry
κ_k times what they learn). The cap, 10, is measured, not derived: the sum of the cross paths
passes the own path's bound on every coupled arm, yet arms up to κ 9 track, and slowing by 1/κ_k
everywhere made the Panda's realistic run miss (1.41e-3 → 2.07e-3 rad) and moved the robot
table's Kinova 1.8× (within the floors); the KR5 diverges at factor 1 on its wrist and tracks at
0.5 (1.4e-4 rad over 0.3–1 s) and at the cap's 0.33 (docs/method.md). Two robot-table arms pass
the cap, on their wrists: Alex's, κ 11.2 (factor 0.89; 4.55e-6 → 5.14e-6 rad), and the Kinova on
ANYmal's (0.89; its max Cartesian error 0.240 → 0.239 mm).

**The sensing chain's lag.** A scenario's measurement delay d·T, velocity filter (time constant
1/(2π f_c)) and current loop (τ_c) add ``lag`` to every velocity loop (``Scenario.loop_lag``).
The velocity loop is an integrator closed at its rate ρ: its phase margin is 90° less
ρ(T/2 + lag), T/2 the zero-order hold's. The rule keeps that phase at most ``LAG_PHASE_MAX``
(π/4: 45° of margin left) by aiming at ρT = min(``RHO_T``, (π/4) T / (T/2 + lag))
(``loop_rate``; without lag the hold alone would allow 1.57, so ``RHO_T`` binds and nothing
changes), and scales by the same ratio what is sized on the velocity loop: the poles, the
Adaline's share of its Γ bound and the friction time constant; K_i's bound stays at most half
the slower loop's ρT.

**The learning rate under a delay.** A torque applied d periods after the state it answers
(a measurement delay, or a robot that applies each command at its next tick) changes the
sampled Adaline loop above to S_{k+1} = S_k − a S_{k−d} + (T/H_jj) u_{k−d}, u_{k+1} = u_k −
TΓ_j|X|² S_k, whose characteristic polynomial is (z − 1)² z^d + a(z − 1) + b. Its Schur bound
on b/a = Γ_j|X|²T/K_d,j is 1 without delay (the Jury result above) and shrinks with d: 0.49 at
d = 1, 0.31 at d = 2 for a = 0.1, about 1/(d + 1) as a → 0 (``delayed_learning_bound``, found
by bisection on the roots). The rule takes d from the pure delays it is told (the scenario's
measurement delay, a driver's command delay: ``delay``), the filter's and current loop's lags
being in the ratio above, and uses the smaller of that bound and the ratio as the Adaline's share. Measured in nsmc's simulator on the FR3 model with a one-period delay:
the rule's Γ without it diverged in 23 ms (joint 7), Γ × 0.1 did not.

**Two learning loops under a delay.** The friction weights (``friction_learning_rate``) integrate
the same S_r as the Adaline's other weights: their loop gains add, b/a = Γ_j|X|²T/K_d,j +
Γ_f,j|φ|²T/K_d,j, the second up to β = n T Γ_f,j / K_d,j (``friction_loop_gain``, ``RHO_T``/2 at
the rule's rate). Each sized to its own bound, the sum passes the delayed one: on the FR3 model
(armature 0.1 kg m², 0.2 N m dry friction per joint, one period of delay) the Adaline at its 0.475
and the friction loop's 0.25 on top saturated every joint at once in nsmc's simulator (all of τ's
power above 25 Hz). Under a delay (d ≥ 1) the rule scales both learning rates by one factor so
that together they use ``DELAYED_LEARNING_SHARE`` (½) of the delayed bound: measured on that model
with one period of delay, at the whole bound shared the torque still chattered (29 % of joint 4's
power above 25 Hz), at half of it 3 %, the tracking unchanged (2.5e-4 rad, the delay's own lag).
The Adaline alone (no friction learning) keeps its delayed bound as above: on that model it left
11 % on joint 4 there (8 % at half the bound), and halving it under the realistic preset's delay
cost the frictionless UR5 and Panda tracking (5.7e-4 → 6.1e-4, 1.07e-3 → 1.25e-3 rad). Runs
without a delay keep the rule above unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.control.controller import RefSample
from nsmc.control.gain_rule import coupling, joint_inertia, matched_gains
from nsmc.control.measurement_noise import DECIDING_TORQUE_SHARE, MeasurementChain, filter_cutoffs, noise_torque_power
from nsmc.control.registry import controller_class
from nsmc.robots.robot import Robot

#: ρT the rule aims at (stable up to about 0.9 measured; margin for coupling away from q_d(0))
RHO_T = 0.5
#: the phase the loop's lags may take at the velocity loop's rate ρ [rad] (module docstring,
#: "The sensing chain's lag"): π/4 keeps 45° of the integrator's 90° phase margin
LAG_PHASE_MAX = np.pi / 4


#: under a pure delay, the share of ``delayed_learning_bound`` the Adaline's and the friction
#: weights' loops use together (module docstring, "Two learning loops under a delay")
DELAYED_LEARNING_SHARE = 0.5


def delayed_learning_bound(a: float, delay: int) -> float:
    """The largest Γ|X|²T/K_d for which (z − 1)² z^d + a(z − 1) + b, b = Γ|X|²T²/H, keeps every
    root inside the unit circle (module docstring, "The learning rate under a delay"); 1 for d = 0."""
    if delay <= 0:
        return 1.0
    loop = np.polymul([1.0, -2.0, 1.0], [1.0] + [0.0] * delay)

    def stable(ratio: float) -> bool:
        poly = loop.copy()
        poly[-2] += a
        poly[-1] += -a + ratio * a
        return bool(np.max(np.abs(np.roots(poly))) < 1.0)

    if not stable(1e-9):
        return 0.0
    low, high = 0.0, 1.0
    for _ in range(40):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return low


def loop_rate(dt: float, lag: Any = 0.0) -> Any:
    """ρT the rule aims at for a loop sampled at ``dt`` whose sensing and actuation add ``lag``
    [s]: RHO_T, or less where ρ (T/2 + lag) would exceed LAG_PHASE_MAX (per joint where ``lag``
    is one value per joint)."""
    rate = np.minimum(RHO_T, LAG_PHASE_MAX * dt / (dt / 2 + np.asarray(lag, dtype=float)))
    return float(rate) if np.ndim(rate) == 0 else rate


#: ω / α: the velocity loop's pole this many times faster than the position error's
POLE_RATIO = 7.0
#: c in Γ_j = c K_d,j / (T X²): the share of the discrete stability bound b < a used
GAMMA_MARGIN = 1.0


#: the margin on a loss the URDF declares where the rule uses it as a bound: the plant's damping at
#: least D/m ("A damped joint's position pole")
DECLARED_LOSS_MARGIN = 1.5


def damped_alpha(alpha: Any, kd: np.ndarray, damping: np.ndarray) -> Any:
    """α_j = α (K_d,j + D_j/m)/K_d,j: a damped joint's position pole against its whole velocity
    loop (module docstring, "A damped joint's position pole"); α unchanged without damping."""
    damping = np.asarray(damping, dtype=float)
    if not np.any(damping > 0):
        return alpha
    kd = np.asarray(kd, dtype=float)
    return np.asarray(alpha, dtype=float) * (1.0 + damping / (DECLARED_LOSS_MARGIN * kd))


def poles(robot: Robot, q: np.ndarray, dt: float, rho_t: Any = RHO_T) -> tuple[Any, Any]:
    """(α, ω) [1/s] for the control period ``dt`` [s] at configuration q, the coupled velocity
    loop at ``rho_t`` (``loop_rate``)."""
    omega = rho_t / (dt * coupling(joint_inertia(robot, q)))
    return omega / POLE_RATIO, omega


def effort_scale(
    robot: Robot, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray, q0, v0, alpha: np.ndarray, omega: np.ndarray
) -> float:
    """The largest s ≤ 1 such that the poles sα, sω keep the start torque of a law that feeds
    back the start error within the effort limits (module docstring, "The effort limits")."""
    model = robot.model
    H = joint_inertia(robot, q_d[0])
    dq0 = pin.difference(model, q_d[0], np.asarray(q0, dtype=float))
    dv0 = np.asarray(v0, dtype=float) - v_d[0]
    a = np.abs(H @ (alpha * omega * dq0))  # s² term
    b = np.abs(H @ ((alpha + omega) * dv0))  # s term
    spare = robot.effort_limit - np.abs(pin.rnea(model, robot.data, q_d[0], v_d[0], a_d[0]))
    scale = 1.0
    for j in np.flatnonzero(np.isfinite(spare) & (spare > 0)):
        if a[j] + b[j] <= spare[j]:
            continue
        # positive root of a s² + b s − spare = 0 (a bound on |s² A + s B| ≤ spare)
        root = 2 * spare[j] / (b[j] + np.sqrt(b[j] ** 2 + 4 * a[j] * spare[j]))
        scale = min(scale, float(root))
    return scale


def law_effort_scale(name: str, robot: Robot, q_d, v_d, a_d, q0, v0, alpha: float, omega: float) -> float:
    """``effort_scale`` at the poles (α, ω) for the law ``name``; 1 for a law whose start
    torque does not depend on the start error (``Controller.feeds_back_start_error``)."""
    if not controller_class(name).feeds_back_start_error:
        return 1.0
    return effort_scale(robot, q_d, v_d, a_d, q0, v0, np.full(robot.n, alpha), np.full(robot.n, omega))


def learning_rate(kd: np.ndarray, x2: float, dt: float, margin: float = GAMMA_MARGIN) -> np.ndarray:
    """Γ_j = c K_d,j / (T X²): the Adaline's rate per neuron, a share c of the bound Γ_j X² T < K_d,j."""
    return margin * kd / (dt * x2)


def largest_input(
    inputs: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    q_d,
    v_d,
    a_d,
    first: np.ndarray,
    factors: np.ndarray | None = None,
) -> float:
    """max |X|² along the reference at perfect tracking (q = q_d, q̇ = q̇_r = q̇_d, q̈_cont = q̈_d)
    and at the first sample ``first`` (the law's own X at t₀, the start offset included); with
    ``factors``, Σ_i f_i X_i²: an input whose weights learn at f_i Γ_j adds f_i X_i² to the
    learning loop's gain (0: weights that do not learn add nothing)."""
    f = np.ones(first.size) if factors is None else factors
    along = max(float(x @ (f * x)) for x in (inputs(q, v, v, a) for q, v, a in zip(q_d, v_d, a_d)))
    return max(along, float(first @ (f * first)))


#: K_i, the ripple side: σ moves by ±T each period, so τ_j steps by K_d,j K_i,j T. The rule
#: sizes that step to a share of the joint's own torque variation along the reference,
#: K_d,j K_i,j T = RIPPLE_SHARE × std(τ_ref,j), so that the ripple's share of the torque's power
#: stays alike on every joint of every arm (docs/robots.md: measured on planar2, the UR5 and the
#: Panda), at least SIGN_GAIN_MIN [1/s]. 0.0175: the 1 % floor over the dev arms' ripple (2.0–5.7
#: steps above 25 Hz; (0.0175 × 5.7)² = 1 %), allowed by the coupling limit below (it was 0.01).
RIPPLE_SHARE = 0.0175
SIGN_GAIN_MIN = 0.003
#: the coupled ripple a joint may carry, in its own steps (module docstring, "The ripple through
#: the coupling"): the dev arms' largest c_j/δ_j, 1.41, rounded up
COUPLED_RIPPLE_MAX = 1.5
#: K_i, the stability side (module docstring, "The sign integral's gain"): the largest K_i,j λ_j T κ, the
#: sampled loop gain of the relay's continuous stand-in K_i tanh(λ S_q) (eq. 16) through the
#: Adaline; runs diverged or saturated from 0.30 (double pendulum, 120 s) to 0.5 (planar2, UR5, Panda)
#: and chattered at 0.25 (the Romeo arm): half of that
SIGN_LOOP_MAX = 0.125
#: ... and at most this share of the velocity loop's own ρT (the bound slows with that loop under a lag)
SIGN_LOOP_SHARE = 0.5


#: n/t_L over ρ = RHO_T/T: the friction loop's fastest rate as a share of the velocity loop's
#: (module docstring, "Dry friction"): ½ gives the fastest mode the damping ratio 1/√2
FRICTION_RATE_SHARE = 0.5


def friction_time(n: int, dt: float, rho_t: float = RHO_T) -> float:
    """t_L [s] = n / (FRICTION_RATE_SHARE ρ), ρ = ρT / T: the friction weights' time constant per
    unit |φ|² (module docstring, "Dry friction")."""
    return n * dt / (FRICTION_RATE_SHARE * rho_t)


def friction_learning_rate(kd: np.ndarray, friction: np.ndarray, dt: float, rho_t: float = RHO_T) -> np.ndarray:
    """Γ_f,j = K_d,j / t_L on the joints whose URDF declares dry friction (F_j > 0), 0 elsewhere
    (those neurons keep Γ_j)."""
    kd = np.asarray(kd, dtype=float)
    return np.where(np.asarray(friction) > 0, kd / friction_time(kd.size, dt, rho_t), 0.0)


#: declared dry friction below this share of a joint's largest reference torque gets no friction
#: weights of its own (module docstring, "Dry friction": where the friction matters)
FRICTION_LOAD_SHARE = 0.02


def significant_friction(robot: Robot, q_d, v_d, a_d) -> np.ndarray:
    """The URDF's dry friction F_j on the joints where it is at least ``FRICTION_LOAD_SHARE`` of the
    largest |τ_ref,j| along the reference (rnea of the nominal model), 0 elsewhere."""
    friction = np.asarray(robot.friction, dtype=float)
    if not np.any(friction > 0):
        return friction
    peak = np.max(np.abs(reference_torque(robot, q_d, v_d, a_d)), axis=0)
    return np.where(friction >= FRICTION_LOAD_SHARE * peak, friction, 0.0)


#: declared damping whose load D_j max|q̇_d,j| is below this share of a joint's largest reference
#: torque does not call for the damping weights (module docstring, "Damping: the v_r weights")
DAMPING_LOAD_SHARE = 0.5
#: the damping weights' loop gain, Γ_v,j V² T / (K_d,j + D_j), a share of its sampled bound 1
DAMPING_RATE_SHARE = 0.25


def significant_damping(robot: Robot, q_d, v_d, a_d) -> np.ndarray:
    """The URDF's damping D_j on the joints whose damping load D_j max|q̇_d,j| is at least
    ``DAMPING_LOAD_SHARE`` of the largest |τ_ref,j| along the reference, 0 elsewhere."""
    damping = np.asarray(robot.damping, dtype=float)
    if not np.any(damping > 0):
        return damping
    peak = np.max(np.abs(reference_torque(robot, q_d, v_d, a_d)), axis=0)
    load = damping * np.max(np.abs(v_d), axis=0)
    return np.where((load > 0) & (load >= DAMPING_LOAD_SHARE * peak), damping, 0.0)


def damping_input_size(law, robot: Robot, q_d, v_d, q0, v0, dt: float) -> float:
    """V²: the largest |v_r|² along the reference at perfect tracking (v_r = q̇_d) and along the
    law's ideal start transient, S_r = 0 and σ = 0: Δq̇ + α Δq = S_d = S(t₀) e^{−k t}, so
    Δq(t) = e^{−αt} Δq₀ + S(t₀)(e^{−kt} − e^{−αt})/(α − k) and v_r = q̇ = q̇_d + Δq̇."""
    g = law.resolve_gains(law.params, robot.n)
    alpha, k = g["alpha"], g["k"]
    dq0 = pin.difference(robot.model, q_d[0], q0)
    s0 = (v0 - v_d[0]) + alpha * dq0
    t = np.arange(len(v_d))[:, None] * dt
    ea, ek = np.exp(-alpha * t), np.exp(-k * t)
    same = np.isclose(alpha, k)
    dq = ea * dq0 + s0 * np.where(same, t * ea, (ek - ea) / np.where(same, 1.0, alpha - k))
    v_r = v_d + (-alpha * dq + s0 * ek)
    return max(float(np.max(np.sum(v_d**2, axis=1))), float(np.max(np.sum(v_r**2, axis=1))))


def damping_learning_rate(kd: np.ndarray, damping: np.ndarray, v2: float, dt: float, share) -> np.ndarray:
    """Γ_v,j = c (K_d,j + D_j) / (T V²): the damping weights' rate, a share c of their sampled
    bound, ``damping_loop_gain`` < 1 (module docstring, "Damping: the v_r weights")."""
    return share * (np.asarray(kd, dtype=float) + np.asarray(damping, dtype=float)) / (dt * v2)


def damping_loop_gain(v_r_gamma: np.ndarray, kd: np.ndarray, damping: np.ndarray, v2: float, dt: float) -> np.ndarray:
    """Γ_v,j V² T / (K_d,j + D_j): the damping weights' sampled loop gain (stable below 1)."""
    return np.asarray(v_r_gamma, dtype=float) * v2 * dt / (np.asarray(kd, dtype=float) + np.asarray(damping, dtype=float))


#: a joint whose URDF damping settles its velocity within this many control periods' worth of
#: its inertia (D_j T / H_jj at q_d(0) at least this) is damping-dominated (module docstring,
#: "Joints their damping holds"): its q̈_cont weights do not learn
DAMPING_DOMINATED = 1.0


def damping_dominated(robot: Robot, q: np.ndarray, dt: float) -> np.ndarray:
    """Per DOF, whether D_j T / H_jj(q) ≥ ``DAMPING_DOMINATED``: the joint's velocity answers a
    torque held over one period as τ/D_j, not τT/H_jj."""
    return np.asarray(robot.damping, dtype=float) * dt >= DAMPING_DOMINATED * np.diag(joint_inertia(robot, q))


def friction_loop_gain(friction_gamma: np.ndarray, kd: np.ndarray, dt: float) -> np.ndarray:
    """β_j = n T Γ_f,j / K_d,j: the friction loop's sampled gain at |φ|² = n (stable below 1)."""
    kd = np.asarray(kd, dtype=float)
    return kd.size * dt * np.asarray(friction_gamma, dtype=float) / kd


def sign_loop_gain(ki: np.ndarray, lam: np.ndarray, dt: float, kappa: float) -> np.ndarray:
    """K_i,j λ_j T κ per joint: the sampled rate of the tanh path of q̈_cont (eq. 16), coupled
    like the velocity loop (κ = λ_max(H⁻¹ diag H)); the rule keeps it ≤ ``sign_loop_bound``."""
    return np.asarray(ki) * np.asarray(lam) * dt * kappa


def reference_torque(robot: Robot, q_d, v_d, a_d, losses: bool = False) -> np.ndarray:
    """τ_ref = rnea(q_d, q̇_d, q̈_d) of the nominal model along the reference (rows: time), at
    most about 2000 samples (its spread and its peak need no more); with ``losses``, plus the
    URDF's declared D q̇_d + F sign(q̇_d)."""
    stride = max(1, len(q_d) // 2000)
    q_s, v_s, a_s = q_d[::stride], v_d[::stride], a_d[::stride]
    tau = np.array([pin.rnea(robot.model, robot.data, q, v, a) for q, v, a in zip(q_s, v_s, a_s)])
    return tau + robot.damping * v_s + robot.friction * np.sign(v_s) if losses else tau


#: the reference load, as a share of a joint's effort limit, above which the rule turns the NSMC's
#: anti-windup on (module docstring, "The Adaline at the effort limit"): a load step's torque peak
#: through the loop's integral actions stays below twice the load
HOLD_LOAD_SHARE = 0.5


def load_share(robot: Robot, q_d, v_d, a_d) -> float:
    """max over the reference and the joints with a finite effort limit of |τ_ref,j| / τ_lim,j
    (0 for a model without limits)."""
    limited = np.isfinite(robot.effort_limit) & (robot.effort_limit > 0)
    if not limited.any():
        return 0.0
    tau = reference_torque(robot, q_d, v_d, a_d)
    return float(np.max(np.abs(tau[:, limited]) / robot.effort_limit[limited]))


def sign_gain(robot: Robot, kd: np.ndarray, q_d, v_d, a_d, dt: float, lam: float | np.ndarray, rho_t: Any = RHO_T) -> np.ndarray:
    """K_i per joint: the ripple rule above (τ_ref = rnea(q_d, q̇_d, q̈_d) of the nominal model),
    at most the stability bound K_i,j λ_j T κ = ``sign_loop_bound(rho_t)`` (κ at q_d(0)), then lowered where
    the other joints' steps reach a joint through the coupling (``limit_coupled_ripple``)."""
    tau = reference_torque(robot, q_d, v_d, a_d)
    ripple = np.maximum(RIPPLE_SHARE * tau.std(axis=0) / (kd * dt), SIGN_GAIN_MIN)
    ki = np.minimum(ripple, sign_gain_bound(robot, q_d[0], lam, dt, rho_t))
    step = limit_coupled_ripple(kd * ki * dt, coupled_ripple(joint_inertia(robot, q_d[0]), kd, dt))
    # the coupling limit only lowers K_i, and not below the floor (or the bound, where that is lower)
    return np.minimum(np.maximum(step / (kd * dt), np.minimum(SIGN_GAIN_MIN, ki)), ki)


def coupled_ripple(H: np.ndarray, kd: np.ndarray, dt: float) -> np.ndarray:
    """C with C_jk = K_d,j T |(H⁻¹)_jk| (zero diagonal): the torque step joint j's velocity loop
    makes one period after a unit step of τ_k (module docstring, "The ripple through the coupling")."""
    C = np.asarray(kd, dtype=float)[:, None] * dt * np.abs(np.linalg.inv(H))
    np.fill_diagonal(C, 0.0)
    return C


def limit_coupled_ripple(step: np.ndarray, C: np.ndarray, most: float = COUPLED_RIPPLE_MAX) -> np.ndarray:
    """The steps δ lowered until every joint's coupled ripple (C δ)_j ≤ ``most`` × δ_j: on a joint
    over the limit, the steps of the joints that reach it shrink by one common factor; a joint's
    own step is lowered only as a contributor to another's. Each pass only lowers steps, so the
    passes settle; a few suffice (the heaviest row binds first)."""
    step = np.array(step, dtype=float)
    for _ in range(100):
        coupled = C @ step
        over = coupled > most * step * (1 + 1e-9)
        if not over.any():
            break
        j = int(np.argmax(np.where(over, coupled / np.maximum(most * step, 1e-300), 0.0)))
        step[C[j] > 0] *= most * step[j] / coupled[j]
    return step


def sign_loop_bound(rho_t: Any = RHO_T) -> Any:
    """The largest K_i,j λ_j T κ the rule gives, for a velocity loop aimed at ``rho_t`` (``loop_rate``):
    min(SIGN_LOOP_MAX, SIGN_LOOP_SHARE ρT) (module docstring, "The sign integral's gain K_i")."""
    return np.minimum(SIGN_LOOP_MAX, SIGN_LOOP_SHARE * np.asarray(rho_t, dtype=float))


def sign_gain_bound(robot: Robot, q: np.ndarray, lam: float | np.ndarray, dt: float, rho_t: Any = RHO_T) -> np.ndarray:
    """The largest K_i,j [1/s] with K_i,j λ_j T κ ≤ ``sign_loop_bound(rho_t)`` at configuration q."""
    kappa = coupling(joint_inertia(robot, q))
    return sign_loop_bound(rho_t) / (np.broadcast_to(np.asarray(lam, dtype=float), (robot.n,)) * dt * kappa)


def resolve(
    name: str,
    robot: Robot,
    q_d: np.ndarray,
    v_d: np.ndarray,
    a_d: np.ndarray,
    q0,
    v0,
    dt: float,
    given: dict | None = None,
    pole_pair: tuple[np.ndarray, np.ndarray] | None = None,
    lag: float = 0.0,
    delay: int = 0,
    chain: MeasurementChain | None = None,
    effort_scaling: bool = True,
) -> dict:
    """Complete gains for the law ``name``: its matched-gain rule at the poles ``poles`` gives
    (scaled by ``effort_scale`` for a law that feeds back the start error), K_d ≥ D/2 on damped
    joints, and for the NSMC K_i (ripple rule, at most its stability bound) and Γ_j (its bound).

    Args:
        q_d, v_d, a_d: the reference's samples (rows: time); q0, v0: the start state; dt: T [s].
        given: parameters the entry gives itself; they are kept, and the NSMC's Γ_j is sized
            for them (its bound depends on K_d, α and the input set).
        pole_pair: (α, ω) per joint [1/s] instead of ``poles`` (``nsmc gains --alpha --omega``),
            used as given.
        lag: what the scenario's sensing and actuation add to the loop [s] (``Scenario.loop_lag``):
            the velocity loop's rate, the sign loop's bound, the learning rates and the friction
            time constant shrink with ``loop_rate`` (module docstring, "The sensing chain's lag").
        delay: the pure delay in it, in whole periods (a measurement or command delay): the
            Adaline's learning rate keeps to ``delayed_learning_bound`` ("The learning rate under a delay").
        chain: the encoders' quantum and the velocity filter of the measurement (``Scenario.measurement_chain``;
            None: exact measurements): the NSMC then gets its own velocity filter where the
            quantisation noise would make it chatter, and each joint's loop its lag
            (``nsmc.control.measurement_noise``).
        effort_scaling: False keeps the poles unscaled where a law's start torque would pass an
            effort limit (``nsmc tune``'s box is relative to them: the plant clips τ anyway).
    Returns: the law's parameters as plain floats and lists (TOML-ready), ``given`` included.
    """
    law_class = controller_class(name)
    alpha: float | np.ndarray
    omega: float | np.ndarray
    given = dict(given or {})
    cutoffs = None
    loop_lag: Any = lag  # one value, or one per joint where the NSMC filters its velocity
    if name == "neuro_sliding_mode" and chain is not None and pole_pair is None and "velocity_filter" not in given:
        cutoffs = velocity_filter_cutoffs(robot, q_d, v_d, a_d, dt, lag, chain)
        loop_lag = joint_lag(lag, cutoffs)  # each joint's loop counts its filter
    if pole_pair is not None:
        alpha, omega = pole_pair
    else:
        alpha, omega = poles(robot, q_d[0], dt, loop_rate(dt, loop_lag))
        if effort_scaling:
            scale = law_effort_scale(name, robot, q_d, v_d, a_d, q0, v0, alpha, omega)
            alpha, omega = scale * alpha, scale * omega
    rule = matched_gains(robot, q_d[0], alpha, omega, [name])[name]
    gains = {key: np.asarray(value) for key, value in rule.items()}
    if "kd" in gains:
        gains["kd"] = np.maximum(gains["kd"], robot.damping / 2)
    if name == "neuro_sliding_mode" and pole_pair is None:
        gains["alpha"] = damped_alpha(gains["alpha"], gains["kd"], robot.damping)
    if cutoffs is not None and np.any(cutoffs > 0):
        gains["velocity_filter"] = cutoffs
    flags: dict[str, bool] = {}
    choices: dict[str, Any] = {}  # the NSMC's input set, where the rule chooses it
    if name == "neuro_sliding_mode":
        # Any: the NSMC's first_input and inputs, not Controller's
        law: Any = law_class(**{**{k: list(v) for k, v in gains.items()}, **given})
        kd = law.resolve_gains(law.params, robot.n)["kd"]  # the K_d it runs with (given, scaled)
        if "ki" not in given:
            lam = law.resolve_gains(law.params, robot.n)["lam"]
            gains["ki"] = sign_gain(robot, kd, q_d, v_d, a_d, dt, lam, loop_rate(dt, loop_lag))
        significant = significant_friction(robot, q_d, v_d, a_d)
        if np.any(significant > 0) and not {"friction_inputs", "friction_gamma"} & set(given):
            gains["friction_gamma"] = friction_learning_rate(kd, significant, dt, loop_rate(dt, loop_lag))
        if "friction_gamma" in gains:
            flags["friction_inputs"] = True
        held = damping_dominated(robot, q_d[0], dt)
        if np.any(held) and "a_cont_rate" not in given:
            gains["a_cont_rate"] = np.where(held, 0.0, 1.0)  # "Joints their damping holds"
        damping_share: Any = 0.0
        # not beside the friction weights: two integral loops of their own on one S_r ("Damping: the v_r weights")
        damped = np.any(significant_damping(robot, q_d, v_d, a_d) > 0) and "friction_gamma" not in gains
        if damped and not {"inputs", "v_r_gamma"} & set(given):
            choices["inputs"] = "q+v_r+a_cont"  # v_r carries q̇_d ("Damping: the v_r weights")
            damping_share = DAMPING_RATE_SHARE * loop_rate(dt, loop_lag) / RHO_T
            law = law_class(**{**{k: list(v) for k, v in gains.items()}, **choices, **given})
            v2 = damping_input_size(law, robot, q_d, v_d, q0, v0, dt)
            gains["v_r_gamma"] = damping_learning_rate(kd, robot.damping, v2, dt, damping_share)
            if "anti_windup" not in given:  # a loop that fast must not learn from a torque the plant clips
                flags["anti_windup"] = True
        if "anti_windup" not in given and load_share(robot, q_d, v_d, a_d) > HOLD_LOAD_SHARE:
            flags["anti_windup"] = True  # (28) learns only from applied torque ("The Adaline at the effort limit")
        if "gamma" not in given:
            law = law_class(**{**{k: list(v) for k, v in gains.items()}, **flags, **choices, **given})
            # the Adaline's loop slows with the velocity loop, and a delay shrinks its bound
            a = loop_rate(dt, loop_lag) / coupling(joint_inertia(robot, q_d[0]))  # ω T, the per-joint K_d T / H_jj
            bound = np.vectorize(delayed_learning_bound)(a, delay)
            share = GAMMA_MARGIN * np.minimum(loop_rate(dt, loop_lag) / RHO_T, bound)
            if delay > 0 and {"friction_gamma", "v_r_gamma"} & set(gains):  # learning loops under one delayed bound
                friction = (
                    float(np.max(friction_loop_gain(gains["friction_gamma"], kd, dt))) if "friction_gamma" in gains else 0.0
                )
                scale = np.minimum(1.0, DELAYED_LEARNING_SHARE * bound / (share + friction + damping_share))
                share = share * scale
                for key in ("friction_gamma", "v_r_gamma"):
                    if key in gains:
                        gains[key] = scale * gains[key]
            x2 = run_input_size(law, robot, q_d, v_d, a_d, q0, v0)
            if law.has_posture_inputs() and "q_gamma" not in given:  # the posture weights' own share ("The posture weights")
                # an integral loop on S_r proportional to K_d + D, as the damping weights' (the joint's damping in its loop)
                gains["q_gamma"] = learning_rate(
                    kd + robot.damping, posture_input_size(robot, q_d, q0, law.params.bias), dt, POSTURE_SHARE * share
                )
                share = (1.0 - POSTURE_SHARE) * share
                if "anti_windup" not in given:  # a fast integral loop must not learn from a torque the plant clips
                    flags["anti_windup"] = True
            gains["gamma"] = learning_rate(kd, x2, dt, share)
        cross = cross_path_share(joint_inertia(robot, q_d[0]))
        if "a_cont_rate" not in given and np.any(cross < 1):  # after Γ: its X² counts them whole ("The cross paths")
            gains["a_cont_rate"] = gains.get("a_cont_rate", np.ones(robot.n)) * cross
    out = {key: [float(x) for x in value] if np.ndim(value) else float(value) for key, value in gains.items()}
    if "friction_gamma" in gains:
        out["friction_inputs"] = True
    if flags.get("anti_windup"):
        out["anti_windup"] = True
    return {**out, **choices, **given}


#: κ_k up to which the cross paths of joint k's velocity weights learn at Γ_j unslowed (module
#: docstring, "The cross paths of the velocity weights"): measured, not derived
CROSS_PATH_CAP = 10.0


def cross_path_share(H: np.ndarray) -> np.ndarray:
    """Per DOF k, min(1, CROSS_PATH_CAP / κ_k), κ_k = Σ_j |(H⁻¹)_kj| H_jj / ((H⁻¹)_kk H_kk) ≥ 1:
    the rate factor on every neuron's weights on q̈_cont,k (module docstring, "The cross paths of
    the velocity weights")."""
    inverse, moments = np.linalg.inv(H), np.diag(H)
    kappa = (np.abs(inverse) @ moments) / (np.diag(inverse) * moments)
    return np.minimum(1.0, CROSS_PATH_CAP / kappa)


def joint_lag(lag: float, cutoffs: np.ndarray) -> np.ndarray:
    """Per joint, the chain's lag plus that of the law's velocity filter, 1/(2π f_v) (none at f_v = 0)."""
    return lag + np.where(cutoffs > 0, 1.0 / (2 * np.pi * np.where(cutoffs > 0, cutoffs, 1.0)), 0.0)


def velocity_filter_cutoffs(robot: Robot, q_d, v_d, a_d, dt: float, lag: float, chain: MeasurementChain) -> np.ndarray:
    """The NSMC's velocity filter, one cutoff for every joint (``measurement_noise``): the torque
    the reference needs, τ_ref = rnea(q_d, q̇_d, q̈_d) + D q̇_d + F sign(q̇_d) with the URDF's declared
    losses (bounds, not a model in the loop), gives each joint's signal; K_d,j and α_j follow the lag."""
    tau = reference_torque(robot, q_d, v_d, a_d, losses=True)
    H = joint_inertia(robot, q_d[0])
    kappa = coupling(H)

    def gains_at(j: int, cutoff: float) -> tuple[float, float]:
        omega = float(loop_rate(dt, joint_lag(lag, np.array([cutoff]))[0])) / (dt * kappa)
        kd = max(omega * H[j, j], robot.damping[j] / 2)
        return kd, float(damped_alpha(omega / POLE_RATIO, kd, robot.damping[j]))

    # a joint with declared dry friction F_j: its torque moves through ±F_j as the joint sticks and slips
    # (the friction weights, the stick band) whatever the reference asks; its variance there, F_j²/3
    # (uniform over ±F_j), is the least signal it has (Talos' wrist: 0.1 % above 25 Hz measured, 96 %
    # predicted from the reference's 0.002 N m alone)
    signal = np.maximum(tau.var(axis=0), robot.friction**2 / 3)
    # a joint decides the status where its RMS torque, the noise's included, is DECIDING_TORQUE_SHARE of the largest
    noise = np.array([noise_torque_power(chain, j, *gains_at(j, 0.0), 0.0) for j in range(robot.n)])
    rms = np.sqrt(np.mean(tau**2, axis=0) + noise)
    deciding = rms >= DECIDING_TORQUE_SHARE * rms.max()
    cutoffs = filter_cutoffs(chain, gains_at, signal, deciding)
    # one cutoff for every joint, the lowest: a joint's velocity noise reaches every joint's torque
    # through the Adaline's inputs (measurement_noise's docstring)
    return np.full(robot.n, cutoffs[cutoffs > 0].min()) if np.any(cutoffs > 0) else cutoffs


#: the share of the Adaline's learning bound its posture weights (the q block and the bias) take,
#: each part sized on its own inputs' largest |X|²: ζ = 1/√2 at the fastest mode (ρT = 0.5), as
#: the friction loop (docs/method.md, "The posture weights")
POSTURE_SHARE = 0.25


def posture_input_size(robot: Robot, q_d, q0, bias: bool) -> float:
    """Q²: the largest |q ⊖ q_neutral|² (the law's q inputs) along the reference and at the start
    q0, plus 1 for the bias input where the law has one."""
    model, origin = robot.model, pin.neutral(robot.model)
    q2 = max(float(np.sum(pin.difference(model, origin, q) ** 2)) for q in [*q_d, np.asarray(q0, dtype=float)])
    return q2 + (1.0 if bias else 0.0)


def run_input_size(law, robot: Robot, q_d, v_d, a_d, q0, v0) -> float:
    """X² of ``learning_rate``: the largest |X|² an NSMC ``law`` (its input set, α, k, ...) sees
    on this reference from (q0, v0): along the reference and at its first sample, each input
    counted at the factor its weights learn with (``a_cont_rate``)."""
    first = law.first_input(robot, q0, v0, RefSample(q_d[0], v_d[0], a_d[0]))  # leaves the law reset
    return largest_input(law.inputs, q_d, v_d, a_d, first, law.input_factors)


def learning_rate_ratio(law, robot: Robot, q_d, v_d, a_d, q0, v0, dt: float) -> np.ndarray:
    """Per neuron, Γ_j X² T / K_d,j of an NSMC ``law``: the sampled loop is stable below 1."""
    x2 = run_input_size(law, robot, q_d, v_d, a_d, q0, v0)
    gains = law.resolve_gains(law.params, robot.n)
    # with inertia_scaling both K_d and Γ are multiplied by H_jj(q0): the ratio does not change
    return gains["gamma"] * x2 * dt / gains["kd"]
