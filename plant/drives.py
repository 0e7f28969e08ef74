"""The carts' drives: the identified first-order model, a stepping motor, a DC servo motor.

Thesis 6.2: the rig's carts are driven by stepping motors on ball screws, which do not move
the cart smoothly at low velocity; it proposes servo motors instead.  The plant of
:mod:`pendulum3d.plant.model` has only the identified motor/cart models (3.37)/(3.38); this
module adds the two motors, each moving the cart of one axis (the same motor on both):

- ``stepper``: the controller's voltage commands a velocity through the identified (3.37)/
  (3.38), whose position is quantised into a train of (micro)steps; each step moves the
  rotor's equilibrium by one step length, and the cart settles onto it as the rotor's
  lightly damped second-order single-step response ([Aca82], [Ken94]).  Steps commanded
  faster than the pull-out rate are lost.  Integrated event-exactly: the command and the
  cart's motion between steps are closed forms, the step instants are found as roots, and
  the pendulum's angles are integrated by RK4 with the cart's exact acceleration.
- ``servo``: a DC motor on the ball screw, with an analogue current loop and a velocity
  loop (both PI), tuned so that the closed velocity loop is (3.36) with the identified
  ``K``, ``tau``; current and voltage limits.

The pendulum's equations (3.34)/(3.35) are those of :func:`plant.model.make_accelerations`
with the cart accelerations prescribed by the drive (:func:`prescribed_cart`).
docs/drives.md derives the models and gives every parameter's source.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from pendulum3d.plant.model import (
    STATE_NAMES,
    PendulumModel,
    PendulumParameters,
    make_accelerations,
    make_ball_position,
)

__all__ = [
    "DRIVES",
    "DriveParameters",
    "ServoPendulum",
    "StepperPendulum",
    "make_plant",
    "prescribed_cart",
    "servo_gains",
]

#: The drives of the carts: (3.37)/(3.38) as identified, a stepping motor, a servo motor.
DRIVES = ("identified", "stepper", "servo")


@dataclass(frozen=True)
class DriveParameters:
    """The carts' drive and the parameters of its motor (the same motor on both axes).

    Attributes
    ----------
    drive : {"identified", "stepper", "servo"}
        ``identified``: (3.37)/(3.38) (:class:`plant.model.PendulumModel`, unchanged).
    lead : float
        Ball-screw lead [m/rev], cart travel per motor revolution (stepper and servo).
    steps_per_revolution : float
        Full steps per revolution of the stepping motor (200: the 1.8 deg hybrid motor).
    microsteps : float
        Microsteps per full step of the stepper's driver (1: full-step drive).
    f_step : float
        Natural frequency of the stepper's single-step response [Hz].
    zeta_step : float
        Damping ratio of the single-step response, in (0, 1).
    pullout_rate : float
        Pull-out rate [full steps/s]: steps commanded faster are lost.
    R_motor, L_motor : float
        Armature resistance [Ohm] and inductance [H] of the servo's DC motor.
    k_motor : float
        Torque constant [N m/A], equal to the back-EMF constant [V s/rad] in SI units.
    J_drive : float
        Inertia of rotor, screw and cart reflected onto the motor shaft [kg m^2].
    B_drive : float
        Viscous friction at the motor shaft [N m s/rad].
    I_max, U_max : float
        Current limit [A] and voltage limit [V] of the servo amplifier.
    omega_current : float
        Bandwidth of the closed current loop [rad/s].
    drive_substep : float
        Largest RK4 substep [s] of the drives' integration (the stepper's pieces between
        steps, the servo's whole step).
    """

    drive: str = "identified"
    lead: float = 0.01
    steps_per_revolution: float = 200.0
    microsteps: float = 1.0
    f_step: float = 180.0
    zeta_step: float = 0.1
    pullout_rate: float = 10000.0
    R_motor: float = 1.2
    L_motor: float = 3.3e-4
    k_motor: float = 0.06
    J_drive: float = 2.0e-5
    B_drive: float = 1.0e-4
    I_max: float = 10.0
    U_max: float = 48.0
    omega_current: float = 2000.0
    drive_substep: float = 1.0e-4

    def __post_init__(self) -> None:
        if self.drive not in DRIVES:
            raise ValueError(f"drive must be one of {', '.join(DRIVES)}, got {self.drive!r}")
        for name in ("steps_per_revolution", "microsteps"):
            if not getattr(self, name) >= 1.0:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in (
            "lead", "f_step", "pullout_rate", "R_motor", "L_motor", "k_motor", "J_drive",
            "I_max", "U_max", "omega_current", "drive_substep",
        ):  # fmt: skip
            if not getattr(self, name) > 0.0:  # also rejects NaN
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 < self.zeta_step < 1.0:
            raise ValueError(f"zeta_step must be in (0, 1), got {self.zeta_step!r}")
        if not self.B_drive >= 0.0:
            raise ValueError(f"B_drive must be >= 0, got {self.B_drive!r}")

    @property
    def step_length(self) -> float:
        """Cart travel of one (micro)step [m]: lead / (steps per revolution x microsteps)."""
        return self.lead / (self.steps_per_revolution * self.microsteps)


def prescribed_cart(p: PendulumParameters):
    """The angular accelerations of (3.34)/(3.35) for prescribed cart accelerations.

    :func:`plant.model.make_accelerations` of ``p`` with unit drives (``tau = K = 1``,
    ``b = 0``), called with cart velocity 0 and voltage ``a``, computes the cart
    acceleration ``1.0 * a - 1.0 * 0.0 = a`` exactly, so its angular accelerations are those
    of (3.34)/(3.35) driven by the cart acceleration ``a`` (the cart velocity enters nowhere
    else): the one code of the pendulum's equations serves every drive.

    Returns
    -------
    callable
        ``accelerations(psi, psi_dot, 0.0, vartheta, vartheta_dot, 0.0, x_ddot, y_ddot)``
        returning ``(psi_ddot, x_ddot, vartheta_ddot, y_ddot)`` [rad/s^2, m/s^2, ...].
    """
    unit = replace(p, tau_x=1.0, K_x=1.0, b_x=0.0, tau_y=1.0, K_y=1.0, b_y=0.0)
    return make_accelerations(unit)


def _saturated(V: float, limit: float) -> float:
    """``V`` clipped to ``+-limit`` [V]; ``limit = 0`` is no limit (as PendulumModel.step)."""
    return min(max(V, -limit), limit) if limit > 0.0 else V


def command_axes(p: PendulumParameters) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(gain, damping)`` of the commanded velocity per axis: ``v' = gain V - damping v``.

    (3.37)/(3.38) with the ball-screw friction of plant.model: gain ``K / tau`` [m/(V s^2)],
    damping ``1 / tau + b`` [1/s].
    """
    return (
        (p.K_x / p.tau_x, 1.0 / p.tau_x + p.b_x),  # (3.37)
        (p.K_y / p.tau_y, 1.0 / p.tau_y + p.b_y),  # (3.38)
    )


class _StepperAxis:
    """One axis of the stepper: the commanded motion, the step counts and the cart.

    The command is the identified cart (3.37)/(3.38), position ``p`` and velocity ``v``
    relative to the start; the driver's count is ``n_c = floor(p / d + 1/2)`` (a step each
    time ``p`` passes half a step length); the rotor's equilibrium is ``n_e d`` with
    ``n_e`` the steps executed; the cart is ``x = x_0 + n_e d + e``, where ``e`` obeys
    ``e'' + 2 zeta omega_n e' + omega_n^2 e = 0`` between steps.
    """

    def __init__(self, gain: float, damping: float, d: DriveParameters, x_0: float, v_0: float):
        self.gain, self.damping = gain, damping
        self.length = d.step_length
        self.max_rate = d.pullout_rate * d.microsteps  # [steps/s] of this step length
        self.origin = x_0
        self.p, self.v = 0.0, v_0
        self.n_c = self.n_e = self.lost = 0
        self.e, self.e_dot = 0.0, v_0
        self.first_loss: float | None = None  # time [s] since the start of the first loss

    def position(self) -> float:
        """The cart's position x [m]."""
        return self.origin + self.n_e * self.length + self.e

    def counted(self) -> float:
        """The cart's position as the motor counts it [m]: start plus the steps issued."""
        return self.origin + self.n_c * self.length

    def command(self, V: float) -> None:
        """Hold the voltage ``V`` [V] for the next interval: the closed form's constants."""
        self.v_inf = self.gain * V / self.damping
        self.p_0, self.v_0 = self.p, self.v

    def command_at(self, t: float) -> tuple[float, float]:
        """Commanded position [m] and velocity [m/s] ``t`` [s] into the interval (3.37)."""
        rise = -math.expm1(-self.damping * t)  # 1 - e^(-t / tau), accurate for small t
        excess = self.v_0 - self.v_inf
        return (
            self.p_0 + self.v_inf * t + excess * rise / self.damping,
            self.v_0 - excess * rise,
        )

    def crossings(self, h: float, index: int, events: list) -> None:
        """Append ``(t, index, direction)`` for each step issued within ``(0, h]``.

        The command's velocity changes sign at most once in an interval of held voltage,
        so ``p`` is monotonic on at most two pieces; on each, the levels ``(k + 1/2) d`` it
        passes are found by a safeguarded Newton iteration.
        """
        bounds = [0.0]
        excess = self.v_0 - self.v_inf
        if excess != 0.0 and self.v_inf != 0.0:
            ratio = -self.v_inf / excess  # e^(-damping t) where v = 0
            if 0.0 < ratio < 1.0:
                turn = -math.log(ratio) / self.damping
                if turn < h:
                    bounds.append(turn)
        bounds.append(h)
        count = self.n_c
        d = self.length
        for start, end in zip(bounds, bounds[1:], strict=False):
            p_end = self.command_at(end)[0]
            n_end = math.floor(p_end / d + 0.5)
            if n_end > count:
                for k in range(count, n_end):
                    events.append((self._root((k + 0.5) * d, start, end, 1.0), index, 1))
            elif n_end < count:
                for k in range(count - 1, n_end - 1, -1):
                    events.append((self._root((k + 0.5) * d, start, end, -1.0), index, -1))
            count = n_end
        self.n_c_end = count

    def _root(self, level: float, low: float, high: float, sign: float) -> float:
        """The time in ``[low, high]`` where the monotonic command ``p`` passes ``level``."""
        p_low, p_high = self.command_at(low)[0], self.command_at(high)[0]
        span = p_high - p_low
        t = low + (high - low) * ((level - p_low) / span if span else 0.5)
        t = min(max(t, low), high)
        for _ in range(60):
            position, velocity = self.command_at(t)
            miss = position - level
            if miss * sign > 0.0:
                high = t
            else:
                low = t
            guess = t - miss / velocity if velocity else 0.5 * (low + high)
            if not low < guess < high:
                guess = 0.5 * (low + high)
            if abs(guess - t) <= 1e-15 + 1e-14 * t:
                return guess
            t = guess
        return t

    def issue(self, direction: int, t: float, elapsed: float) -> None:
        """The driver issues one step at ``t`` [s] into the interval (``elapsed`` [s] before).

        Executed unless the commanded rate ``|v| / d`` exceeds the pull-out rate; then the
        rotor falls out of step and the step is lost.
        """
        self.n_c += direction
        if abs(self.command_at(t)[1]) > self.max_rate * self.length:
            self.lost += 1
            if self.first_loss is None:
                self.first_loss = elapsed + t
            return
        self.n_e += direction
        self.e -= direction * self.length  # the equilibrium moved, the cart not yet

    def finish(self, h: float) -> None:
        """End the interval at ``h``: the command's closed form there."""
        self.p, self.v = self.command_at(h)
        self.n_c = self.n_c_end


class StepperPendulum:
    """The pendulum on carts driven by stepping motors (thesis 6.2), event-exact.

    Parameters
    ----------
    p : PendulumParameters
        The plant; its K, tau, b give the commanded velocity (3.37)/(3.38).
    d : DriveParameters
    state : sequence of float, length 8
        Initial state in :data:`STATE_NAMES` order; the cart starts in step with its rotor
        (at an equilibrium, moving at ``x_dot``).

    Attributes
    ----------
    state : list of float, length 8
        As :class:`plant.model.PendulumModel`.
    """

    def __init__(self, p: PendulumParameters, d: DriveParameters, state: Sequence[float]):
        if len(state) != 8:
            raise ValueError(f"state must have 8 elements {STATE_NAMES}, got {len(state)}")
        self.p, self.d = p, d
        self.state: list[float] = [float(value) for value in state]
        (gain_x, damping_x), (gain_y, damping_y) = command_axes(p)
        _, _, x, x_dot, _, _, y, y_dot = self.state
        self.axes = (
            _StepperAxis(gain_x, damping_x, d, x, x_dot),
            _StepperAxis(gain_y, damping_y, d, y, y_dot),
        )
        self.elapsed = 0.0
        self._accelerations = prescribed_cart(p)
        self._ball_position = make_ball_position(p)
        omega = 2.0 * math.pi * d.f_step
        self._sigma = d.zeta_step * omega  # decay rate of the single-step response [1/s]
        self._omega_d = omega * math.sqrt(1.0 - d.zeta_step**2)  # its damped frequency
        self._omega_sq = omega * omega

    def step(self, V_x: float, V_y: float, h: float) -> None:
        """Advance by ``h`` [s] with the voltages [V] held, step by step.

        Between two steps (of either axis) the carts move by the closed form and the
        angles by RK4 in substeps of at most ``drive_substep``; at each step the rotor's
        equilibrium jumps by one step length.
        """
        if h <= 0.0:
            if h == 0.0:
                return
            raise ValueError(f"step size must be >= 0, got {h!r}")
        limit = self.p.V_limit
        axis_x, axis_y = self.axes
        axis_x.command(_saturated(V_x, limit))
        axis_y.command(_saturated(V_y, limit))
        events: list = []
        axis_x.crossings(h, 0, events)
        axis_y.crossings(h, 1, events)
        events.sort()
        t = 0.0
        for t_event, index, direction in events:
            self._settle(t_event - t)
            self.axes[index].issue(direction, t_event, self.elapsed)
            t = t_event
        self._settle(h - t)
        axis_x.finish(h)
        axis_y.finish(h)
        self.elapsed += h
        state = self.state
        state[2], state[3] = axis_x.position(), axis_x.e_dot
        state[6], state[7] = axis_y.position(), axis_y.e_dot

    def _settle(self, span: float) -> None:
        """Move carts (closed form) and angles (RK4) over ``span`` [s] between two steps."""
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.d.drive_substep - 1e-9))
        dt = span / n
        half, sixth = 0.5 * dt, dt / 6.0
        # The transition of (e, e') over dt/2 of e'' + 2 sigma e' + omega_n^2 e = 0.
        decay = math.exp(-self._sigma * half)
        c, s = math.cos(self._omega_d * half), math.sin(self._omega_d * half)
        wd, sigma, w2 = self._omega_d, self._sigma, self._omega_sq
        m11, m12 = decay * (c + sigma / wd * s), decay * s / wd
        m21, m22 = -decay * w2 / wd * s, decay * (c - sigma / wd * s)
        damping = 2.0 * sigma
        acc = self._accelerations
        axis_x, axis_y = self.axes
        ex, ex_dot, ey, ey_dot = axis_x.e, axis_x.e_dot, axis_y.e, axis_y.e_dot
        psi, psi_dot, _, _, vt, vt_dot, _, _ = self.state
        for _ in range(n):
            ax1 = -w2 * ex - damping * ex_dot
            ay1 = -w2 * ey - damping * ey_dot
            ex, ex_dot = m11 * ex + m12 * ex_dot, m21 * ex + m22 * ex_dot
            ey, ey_dot = m11 * ey + m12 * ey_dot, m21 * ey + m22 * ey_dot
            ax2 = -w2 * ex - damping * ex_dot
            ay2 = -w2 * ey - damping * ey_dot
            ex, ex_dot = m11 * ex + m12 * ex_dot, m21 * ex + m22 * ex_dot
            ey, ey_dot = m11 * ey + m12 * ey_dot, m21 * ey + m22 * ey_dot
            ax4 = -w2 * ex - damping * ex_dot
            ay4 = -w2 * ey - damping * ey_dot
            a1, _, b1, _ = acc(psi, psi_dot, 0.0, vt, vt_dot, 0.0, ax1, ay1)
            psi_dot2, vt_dot2 = psi_dot + half * a1, vt_dot + half * b1
            a2, _, b2, _ = acc(
                psi + half * psi_dot, psi_dot2, 0.0, vt + half * vt_dot, vt_dot2, 0.0, ax2, ay2
            )
            psi_dot3, vt_dot3 = psi_dot + half * a2, vt_dot + half * b2
            a3, _, b3, _ = acc(
                psi + half * psi_dot2, psi_dot3, 0.0, vt + half * vt_dot2, vt_dot3, 0.0, ax2, ay2
            )
            psi_dot4, vt_dot4 = psi_dot + dt * a3, vt_dot + dt * b3
            a4, _, b4, _ = acc(
                psi + dt * psi_dot3, psi_dot4, 0.0, vt + dt * vt_dot3, vt_dot4, 0.0, ax4, ay4
            )
            psi += sixth * (psi_dot + 2.0 * (psi_dot2 + psi_dot3) + psi_dot4)
            vt += sixth * (vt_dot + 2.0 * (vt_dot2 + vt_dot3) + vt_dot4)
            psi_dot += sixth * (a1 + 2.0 * (a2 + a3) + a4)
            vt_dot += sixth * (b1 + 2.0 * (b2 + b3) + b4)
        axis_x.e, axis_x.e_dot, axis_y.e, axis_y.e_dot = ex, ex_dot, ey, ey_dot
        state = self.state
        state[0], state[1], state[4], state[5] = psi, psi_dot, vt, vt_dot

    @property
    def lost_steps(self) -> int:
        """Steps lost on both axes since the start."""
        return self.axes[0].lost + self.axes[1].lost

    def counted_position(self) -> tuple[float, float]:
        """The carts' positions as the motors count them [m] (start plus steps issued)."""
        return self.axes[0].counted(), self.axes[1].counted()

    def currents(self) -> tuple[float, float]:
        """Motor currents [A]: the stepper's phase currents are not modelled, 0."""
        return 0.0, 0.0

    def ball_position(self) -> tuple[float, float, float]:
        """Ball position ``(X_B, Y_B, Z_B)`` in frame 0 [m], (3.20)."""
        psi, _, x, _, vartheta, _, y, _ = self.state
        return self._ball_position(psi, x, vartheta, y)


@dataclass(frozen=True)
class ServoGains:
    """The servo's loop gains (:func:`servo_gains`), per axis.

    Attributes
    ----------
    Kp_v, Ki_v : float
        Velocity PI [A s/rad, A/rad]: ``i* = Kp_v (omega* - omega) + Ki_v z_v``.
    Kp_i, Ki_i : float
        Current PI [V/A, V/(A s)]: ``u = Kp_i (i* - i) + Ki_i z_i + k omega``.
    """

    Kp_v: float
    Ki_v: float
    Kp_i: float
    Ki_i: float


def servo_gains(d: DriveParameters, damping: float) -> ServoGains:
    """PI gains that make the closed velocity loop ``1 / (s / damping + 1)``.

    The current PI cancels the armature's pole (``Ki_i / Kp_i = R / L``) with the back-EMF
    fed forward, so the closed current loop is ``omega_c / (s + omega_c)``.  The velocity
    PI cancels the mechanical pole (``Ki_v / Kp_v = B / J``); the velocity loop is then
    ``s^2 + omega_c s + omega_c k Kp_v / J``, whose slow root is ``-damping`` exactly for
    ``k Kp_v / J = damping (1 - damping / omega_c)``.  The other root is
    ``-(omega_c - damping)``.

    Parameters
    ----------
    d : DriveParameters
    damping : float
        The identified ``1 / tau + b`` of the axis [1/s] (3.37)/(3.38).

    Returns
    -------
    ServoGains
    """
    if not damping < d.omega_current:
        raise ValueError(
            f"omega_current = {d.omega_current:g} rad/s must exceed the velocity loop's "
            f"1/tau = {damping:g} 1/s"
        )
    Kp_v = d.J_drive * damping * (1.0 - damping / d.omega_current) / d.k_motor
    return ServoGains(
        Kp_v=Kp_v,
        Ki_v=Kp_v * d.B_drive / d.J_drive,
        Kp_i=d.L_motor * d.omega_current,
        Ki_i=d.R_motor * d.omega_current,
    )


def make_servo_rates(d: DriveParameters, gains: ServoGains):
    """The derivatives of one servo axis' ``(omega, i, z_v, z_i)``.

    Both PI outputs are clipped (``|i*| <= I_max``, ``|u| <= U_max``); an integrator stops
    where its output is clipped and its error would drive it further (anti-windup by
    clamping).

    Returns
    -------
    callable
        ``rates(omega, i, z_v, z_i, omega*)`` [rad/s, A, rad, A s; rad/s] returning the
        four time derivatives.
    """
    R, L, k, J, B = d.R_motor, d.L_motor, d.k_motor, d.J_drive, d.B_drive
    I_max, U_max = d.I_max, d.U_max
    Kp_v, Ki_v, Kp_i, Ki_i = gains.Kp_v, gains.Ki_v, gains.Kp_i, gains.Ki_i

    def rates(omega, current, z_v, z_i, reference):
        # the clipping written out: this runs four times per substep and axis
        error_v = reference - omega
        demand = Kp_v * error_v + Ki_v * z_v
        if demand > I_max:
            demand, error_v = I_max, min(error_v, 0.0)
        elif demand < -I_max:
            demand, error_v = -I_max, max(error_v, 0.0)
        error_i = demand - current
        voltage = Kp_i * error_i + Ki_i * z_i + k * omega
        if voltage > U_max:
            voltage, error_i = U_max, min(error_i, 0.0)
        elif voltage < -U_max:
            voltage, error_i = -U_max, max(error_i, 0.0)
        return (
            (k * current - B * omega) / J,
            (voltage - R * current - k * omega) / L,
            error_v,
            error_i,
        )

    return rates


class ServoPendulum:
    """The pendulum on carts driven by DC servo motors on ball screws (thesis 6.2).

    Per axis: motor speed ``omega`` [rad/s] (cart ``x' = r omega``, ``r = lead / 2 pi``),
    current ``i`` [A], the integrators ``z_v``, ``z_i`` of the velocity and current PI::

        i* = sat_I(Kp_v (omega* - omega) + Ki_v z_v),  omega* = (K / (1 + tau b)) V / r
        u  = sat_U(Kp_i (i* - i) + Ki_i z_i + k omega)
        L i' = u - R i - k omega,   J omega' = k i - B omega

    integrated with the angles by RK4 in substeps of at most ``drive_substep``.

    Parameters
    ----------
    p : PendulumParameters
    d : DriveParameters
    state : sequence of float, length 8
        Initial state; the motor starts at the speed of ``x_dot`` with its steady current.
    """

    def __init__(self, p: PendulumParameters, d: DriveParameters, state: Sequence[float]):
        if len(state) != 8:
            raise ValueError(f"state must have 8 elements {STATE_NAMES}, got {len(state)}")
        self.p, self.d = p, d
        self.state: list[float] = [float(value) for value in state]
        self.r = d.lead / (2.0 * math.pi)  # [m/rad]
        axes = command_axes(p)
        self.gains = tuple(servo_gains(d, damping) for _, damping in axes)
        self.reference_gains = tuple(gain / damping / self.r for gain, damping in axes)
        motors = []  # per axis (omega, i, z_v, z_i), steady at the speed of x_dot
        for velocity, gains in zip((self.state[3], self.state[7]), self.gains, strict=True):
            omega = velocity / self.r
            current = d.B_drive * omega / d.k_motor
            motors.append(
                (omega, current, current / gains.Ki_v if gains.Ki_v else 0.0,
                 d.R_motor * current / gains.Ki_i)
            )  # fmt: skip
        self.motors = tuple(motors)
        self._rates = tuple(make_servo_rates(d, gains) for gains in self.gains)
        self._accelerations = prescribed_cart(p)
        self._ball_position = make_ball_position(p)

    def step(self, V_x: float, V_y: float, h: float) -> None:
        """Advance by ``h`` [s] with the voltages [V] held: RK4 of motors and angles."""
        if h <= 0.0:
            if h == 0.0:
                return
            raise ValueError(f"step size must be >= 0, got {h!r}")
        limit = self.p.V_limit
        ref_x = self.reference_gains[0] * _saturated(V_x, limit)
        ref_y = self.reference_gains[1] * _saturated(V_y, limit)
        n = max(1, math.ceil(h / self.d.drive_substep - 1e-9))
        dt = h / n
        half, sixth = 0.5 * dt, dt / 6.0
        r, acc = self.r, self._accelerations
        rates_x, rates_y = self._rates
        psi, psi_dot, x, _, vt, vt_dot, y, _ = self.state
        (wx, ix, vx, jx), (wy, iy, vy, jy) = self.motors
        # The four stages written out on plain floats, as PendulumModel.step: per axis the
        # motor's (omega, i, z_v, z_i), then the angles driven by the cart acceleration.
        for _ in range(n):
            dwx1, dix1, dvx1, djx1 = rates_x(wx, ix, vx, jx, ref_x)
            dwy1, diy1, dvy1, djy1 = rates_y(wy, iy, vy, jy, ref_y)
            a1, _, b1, _ = acc(psi, psi_dot, 0.0, vt, vt_dot, 0.0, r * dwx1, r * dwy1)
            wx2, wy2 = wx + half * dwx1, wy + half * dwy1
            psi_dot2, vt_dot2 = psi_dot + half * a1, vt_dot + half * b1
            dwx2, dix2, dvx2, djx2 = rates_x(
                wx2, ix + half * dix1, vx + half * dvx1, jx + half * djx1, ref_x
            )
            dwy2, diy2, dvy2, djy2 = rates_y(
                wy2, iy + half * diy1, vy + half * dvy1, jy + half * djy1, ref_y
            )
            a2, _, b2, _ = acc(
                psi + half * psi_dot, psi_dot2, 0.0, vt + half * vt_dot, vt_dot2, 0.0,
                r * dwx2, r * dwy2,
            )  # fmt: skip
            wx3, wy3 = wx + half * dwx2, wy + half * dwy2
            psi_dot3, vt_dot3 = psi_dot + half * a2, vt_dot + half * b2
            dwx3, dix3, dvx3, djx3 = rates_x(
                wx3, ix + half * dix2, vx + half * dvx2, jx + half * djx2, ref_x
            )
            dwy3, diy3, dvy3, djy3 = rates_y(
                wy3, iy + half * diy2, vy + half * dvy2, jy + half * djy2, ref_y
            )
            a3, _, b3, _ = acc(
                psi + half * psi_dot2, psi_dot3, 0.0, vt + half * vt_dot2, vt_dot3, 0.0,
                r * dwx3, r * dwy3,
            )  # fmt: skip
            wx4, wy4 = wx + dt * dwx3, wy + dt * dwy3
            psi_dot4, vt_dot4 = psi_dot + dt * a3, vt_dot + dt * b3
            dwx4, dix4, dvx4, djx4 = rates_x(
                wx4, ix + dt * dix3, vx + dt * dvx3, jx + dt * djx3, ref_x
            )
            dwy4, diy4, dvy4, djy4 = rates_y(
                wy4, iy + dt * diy3, vy + dt * dvy3, jy + dt * djy3, ref_y
            )
            a4, _, b4, _ = acc(
                psi + dt * psi_dot3, psi_dot4, 0.0, vt + dt * vt_dot3, vt_dot4, 0.0,
                r * dwx4, r * dwy4,
            )  # fmt: skip
            psi += sixth * (psi_dot + 2.0 * (psi_dot2 + psi_dot3) + psi_dot4)
            vt += sixth * (vt_dot + 2.0 * (vt_dot2 + vt_dot3) + vt_dot4)
            psi_dot += sixth * (a1 + 2.0 * (a2 + a3) + a4)
            vt_dot += sixth * (b1 + 2.0 * (b2 + b3) + b4)
            x += r * sixth * (wx + 2.0 * (wx2 + wx3) + wx4)
            y += r * sixth * (wy + 2.0 * (wy2 + wy3) + wy4)
            wx += sixth * (dwx1 + 2.0 * (dwx2 + dwx3) + dwx4)
            ix += sixth * (dix1 + 2.0 * (dix2 + dix3) + dix4)
            vx += sixth * (dvx1 + 2.0 * (dvx2 + dvx3) + dvx4)
            jx += sixth * (djx1 + 2.0 * (djx2 + djx3) + djx4)
            wy += sixth * (dwy1 + 2.0 * (dwy2 + dwy3) + dwy4)
            iy += sixth * (diy1 + 2.0 * (diy2 + diy3) + diy4)
            vy += sixth * (dvy1 + 2.0 * (dvy2 + dvy3) + dvy4)
            jy += sixth * (djy1 + 2.0 * (djy2 + djy3) + djy4)
        self.motors = ((wx, ix, vx, jx), (wy, iy, vy, jy))
        self.state[:] = psi, psi_dot, x, r * wx, vt, vt_dot, y, r * wy

    lost_steps = 0  #: a servo loses no steps

    def counted_position(self) -> tuple[float, float]:
        """The carts' positions as the motors' encoders count them [m] (unquantised)."""
        return self.state[2], self.state[6]

    def currents(self) -> tuple[float, float]:
        """Motor currents ``i_x``, ``i_y`` [A]."""
        return self.motors[0][1], self.motors[1][1]

    def ball_position(self) -> tuple[float, float, float]:
        """Ball position ``(X_B, Y_B, Z_B)`` in frame 0 [m], (3.20)."""
        psi, _, x, _, vartheta, _, y, _ = self.state
        return self._ball_position(psi, x, vartheta, y)


def make_plant(
    p: PendulumParameters, d: DriveParameters, state: Sequence[float]
) -> PendulumModel | StepperPendulum | ServoPendulum:
    """The plant with the drive ``d.drive``: :class:`plant.model.PendulumModel` as it is
    for ``identified``, else :class:`StepperPendulum` or :class:`ServoPendulum`."""
    if d.drive == "stepper":
        return StepperPendulum(p, d, state)
    if d.drive == "servo":
        return ServoPendulum(p, d, state)
    return PendulumModel(p, state)
