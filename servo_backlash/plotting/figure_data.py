"""The data of the paper's figures (and one of ours) as frozen dataclasses, and their CSV form.

No matplotlib here: ``paper_figures`` draws a ``Panel``; ``write_csv`` writes exactly the plotted
points. Each panel is one PNG and one CSV whose header is ``key_columns + (x_column, y_column) +
extra_columns`` (names with units), one row per plotted point.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import step_response
from servo_backlash.core.theory.describing import (
    backlash_describing_function,
    closed_loop_magnitude,
    describing_limit_cycles,
    inverse_motor_response,
    resonance_peak,
)
from servo_backlash.core.theory.limit_cycle import exact_limit_cycles
from servo_backlash.core.theory.transient import half_cycle, half_cycle_motor_angle

__all__ = ['Line', 'Panel', 'write_csv', 'all_figures', 'FIGURE_NAMES']

FloatArray = npt.NDArray[np.float64]
LegendLoc = Literal['best', 'lower right', 'lower center', 'upper left', 'upper right']

# The paper's worked case for the describing-function figures (Figs. 5-7) and Fig. 10.
WORKED = PlantParams(velocity_constant=10.0, motor_time_constant=1.0, coulomb_friction=0.0,
                     backlash_half_width=1.0)
FIG6_N = (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 0.9)
FRICTION_RATIOS = (0.0, 3.0, 5.0)
FIG10_FRICTION_RATIOS = (0.0, 1.0, 3.0, 5.0)
FIG12_FRICTION_RATIOS = (0.0, 2.5, 4.0)
FIG12_STEP = 10.0  # [α]


@dataclass(frozen=True)
class Line:
    """One plotted curve (or set of markers when ``style`` is a marker such as 'o').

    Attributes:
        label: legend text ('' for none).
        x, y: the plotted coordinates.
        key: values of the panel's key_columns for every point of the line.
        extra: arrays (one per extra column) written to the CSV beside x and y.
        style: matplotlib format string ('-', '--', ':', 'o', ...).
    """

    label: str
    x: FloatArray
    y: FloatArray
    key: tuple[float | str, ...] = ()
    extra: tuple[FloatArray, ...] = ()
    style: str = '-'


@dataclass(frozen=True)
class Panel:
    """One figure: title naming the paper's figure, labelled axes, lines, CSV columns."""

    name: str
    title: str
    x_label: str
    y_label: str
    x_column: str
    y_column: str
    key_columns: tuple[str, ...]
    lines: tuple[Line, ...]
    extra_columns: tuple[str, ...] = ()
    log_x: bool = False
    log_y: bool = False
    x_limits: tuple[float, float] | None = None
    y_limits: tuple[float, float] | None = None
    hlines: tuple[float, ...] = ()
    vlines: tuple[float, ...] = ()
    legend_loc: LegendLoc = 'best'

    @property
    def columns(self) -> tuple[str, ...]:
        return self.key_columns + (self.x_column, self.y_column) + self.extra_columns


def _format(value: float | str) -> str:
    if isinstance(value, str):
        return value
    return '' if math.isnan(value) else f'{float(value):.12g}'


def write_csv(panel: Panel, path: Path) -> None:
    """The plotted points of ``panel`` as CSV (header line: the column names with units)."""
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(panel.columns)
        for line in panel.lines:
            for i in range(line.x.size):
                row = list(line.key) + [line.x[i], line.y[i]] + [e[i] for e in line.extra]
                writer.writerow([_format(v) for v in row])


def _arr(values: list[float]) -> FloatArray:
    return np.asarray(values, dtype=float)


def _with(params: PlantParams, *, gain: float | None = None,
          friction_ratio: float | None = None) -> PlantParams:
    alpha = params.backlash_half_width
    return PlantParams(
        velocity_constant=params.velocity_constant if gain is None else gain,
        motor_time_constant=params.motor_time_constant,
        coulomb_friction=params.coulomb_friction if friction_ratio is None
        else friction_ratio * alpha,
        backlash_half_width=alpha)


def figure_5(base: PlantParams = WORKED) -> Panel:
    """Fig. 5: loci of 1/G(jω, θ̂m) (ω = 0..4 rad/s) for several n, C/α = 0 and 3; -G_B(n)."""
    omegas = np.linspace(0.0, 4.0, 201)
    lines = []
    for ratio in (0.0, 3.0):
        p = _with(base, friction_ratio=ratio)
        for n in (0.1, 0.5, 0.9) if ratio else (0.0,):
            values = [inverse_motor_response(float(w), n, p) for w in omegas]
            label = (r'$1/G$, $C/\alpha$ = 0 (any n; the n column is empty)' if not ratio
                     else rf'$1/G$, $C/\alpha$ = {ratio:g}, n = {n:g} (B = {ratio * n:g})')
            lines.append(Line(
                label, _arr([v.real for v in values]), _arr([v.imag for v in values]),
                key=(f'1/G C/alpha={ratio:g}', ratio), style='-' if ratio else '--',
                extra=(np.full(omegas.size, n if ratio else math.nan), omegas)))
    ns = np.linspace(0.0, 1.0, 201)
    locus = [-backlash_describing_function(float(n)) for n in ns]
    lines.append(Line(r'$-G_B(n)$, n = 0 ... 1', _arr([v.real for v in locus]),
                      _arr([v.imag for v in locus]), key=('-G_B', math.nan), style='k-',
                      extra=(ns, np.full(ns.size, math.nan))))
    marks = np.asarray([0.1, 0.3, 0.5, 0.7, 0.9])
    points = [-backlash_describing_function(float(n)) for n in marks]
    lines.append(Line(r'$-G_B$ at n = 0.1, 0.3, ..., 0.9 (points P)',
                      _arr([v.real for v in points]), _arr([v.imag for v in points]),
                      key=('-G_B marks', math.nan), style='ko',
                      extra=(marks, np.full(marks.size, math.nan))))
    cycles = describing_limit_cycles(_with(base, friction_ratio=0.0)).cycles
    crossings = [-backlash_describing_function(c.normalised_backlash) for c in cycles]
    lines.append(Line(
        r'DF limit cycles, $C/\alpha$ = 0: ' + ', '.join(
            f"n = {c.normalised_backlash:.4f} ({'stable' if c.stable else 'unstable'})"
            for c in cycles),
        _arr([v.real for v in crossings]), _arr([v.imag for v in crossings]),
        key=('DF limit cycle C/alpha=0', 0.0), style='rx',
        extra=(_arr([c.normalised_backlash for c in cycles]),
               _arr([c.frequency for c in cycles]))))
    return Panel(
        name='fig05_loci', title=f'Fig. 5: loci of $1/G(j\\omega,\\hat\\theta_m)$ and $-G_B$ '
        f'(K = {base.velocity_constant:g}, $T_m$ = {base.motor_time_constant:g})',
        x_label='Re [-]', y_label='Im [-]', x_column='re [-]', y_column='im [-]',
        key_columns=('curve', 'C/alpha [1/s]'), extra_columns=('n [-]', 'omega [rad/s]'),
        lines=tuple(lines), x_limits=(-1.65, 0.1), y_limits=(-0.05, 1.0))


def figure_6(ratio: float, letter: str, base: PlantParams = WORKED) -> Panel:
    """Fig. 6a-c: |θo/θi| (eq. 12) against ω for several n, one C/α."""
    p = _with(base, friction_ratio=ratio)
    lines = []
    for n in FIG6_N:
        peak = resonance_peak(n, p)
        omegas = np.union1d(np.linspace(0.0, 5.0, 401), [peak.peak_frequency])
        mags = _arr([closed_loop_magnitude(float(w), n, p) for w in omegas])
        lines.append(Line(f'n = {n:g}', omegas, mags, key=(ratio, n)))
    return Panel(
        name=f'fig06{letter}_frequency_response', title=f'Fig. 6({letter}): closed-loop '
        rf'$|\theta_o/\theta_i|$, $C/\alpha$ = {ratio:g} (K = {base.velocity_constant:g}, '
        f'$T_m$ = {base.motor_time_constant:g})',
        x_label=r'$\omega$ [rad/s]', y_label=r'$|\theta_o/\theta_i|$ [-]',
        x_column='omega [rad/s]', y_column='magnitude [-]',
        key_columns=('C/alpha [1/s]', 'n [-]'), lines=tuple(lines), log_y=True)


def figure_7(base: PlantParams = WORKED) -> tuple[Panel, Panel]:
    """Fig. 7a-b: peak M(n) and its frequency ω_r(n) for C/α = 0, 3, 5."""
    ns = np.linspace(0.01, 0.99, 197)
    peak_lines, freq_lines = [], []
    for ratio in FRICTION_RATIOS:
        p = _with(base, friction_ratio=ratio)
        peaks = [resonance_peak(float(n), p) for n in ns]
        label = rf'$C/\alpha$ = {ratio:g}'
        peak_lines.append(Line(label, ns, _arr([q.peak_magnitude for q in peaks]), (ratio,)))
        freq_lines.append(Line(label, ns, _arr([q.peak_frequency for q in peaks]), (ratio,)))
    cycles = describing_limit_cycles(base).cycles
    where = tuple(c.normalised_backlash for c in cycles)
    suffix = f'(K = {base.velocity_constant:g}, $T_m$ = {base.motor_time_constant:g})'
    x_label = r'$n = \alpha/\hat\theta_m$ [-]'
    return (
        Panel(name='fig07a_peak', title=f'Fig. 7(a): frequency-response peak M(n) {suffix}',
              x_label=x_label, y_label=r'$M$ [-]', x_column='n [-]', y_column='M [-]',
              key_columns=('C/alpha [1/s]',), lines=tuple(peak_lines), log_y=True,
              y_limits=(0.05, 2e3), vlines=where),
        Panel(name='fig07b_peak_frequency',
              title=rf'Fig. 7(b): frequency of the peak $\omega_r(n)$ {suffix}',
              x_label=x_label, y_label=r'$\omega_r$ [rad/s]', x_column='n [-]',
              y_column='omega_r [rad/s]', key_columns=('C/alpha [1/s]',),
              lines=tuple(freq_lines), vlines=where),
    )


def figure_10(base: PlantParams = WORKED) -> tuple[Panel, Panel]:
    """Fig. 10a-b: Δ (eq. 28) and T/2 = t2 + t3 against φ - 1 for several C/α."""
    excess = np.geomspace(0.02, 20.0, 241)
    dec_lines, period_lines = [], []
    for ratio in FIG10_FRICTION_RATIOS:
        p = _with(base, friction_ratio=ratio)
        solutions = [half_cycle(p, 1.0 + float(x)) for x in excess]
        kept = [(float(x), s) for x, s in zip(excess, solutions, strict=True)
                if s.decrement is not None]
        xs = _arr([x for x, _ in kept])
        label = rf'$C/\alpha$ = {ratio:g}'
        dec_lines.append(Line(label, xs, _arr([float(s.decrement or 0.0) for _, s in kept]),
                              (ratio,)))
        period_lines.append(Line(label, xs, _arr([float(s.half_period or 0.0) for _, s in kept]),
                                 (ratio,)))
    suffix = f'(K = {base.velocity_constant:g}, $T_m$ = {base.motor_time_constant:g})'
    x_label = r'$\phi_{m0} - 1 = (\hat\theta_{m0} - \alpha)/\alpha$ [-]'
    return (
        Panel(name='fig10a_decrement',
              title=rf'Fig. 10(a): half-period decrement $\Delta$ (eq. 28) {suffix}',
              x_label=x_label, y_label=r'$\Delta$ [-]', x_column='phi-1 [-]',
              y_column='decrement [-]', key_columns=('C/alpha [1/s]',),
              lines=tuple(dec_lines), log_x=True, hlines=(1.0, 0.0)),
        Panel(name='fig10b_half_period',
              title=rf'Fig. 10(b): half period $T/2 = t_2 + t_3$ {suffix}',
              x_label=x_label, y_label=r'$T/2$ [s]', x_column='phi-1 [-]',
              y_column='half_period [s]', key_columns=('C/alpha [1/s]',),
              lines=tuple(period_lines), log_x=True, y_limits=(0.0, 6.0)),
    )


def figure_12(gain: float, letter: str, base: PlantParams = WORKED) -> Panel:
    """Fig. 12a-b: exact step responses θm(t), step 10α, C/α = 0, 2.5, 4."""
    alpha = base.backlash_half_width
    lines = [Line(r'input $\theta_i$', np.asarray([0.0, 30.0]),
                  np.full(2, FIG12_STEP * alpha), ('theta_i', gain, math.nan), style='k:')]
    for ratio in FIG12_FRICTION_RATIOS:
        p = _with(base, gain=gain, friction_ratio=ratio)
        result = step_response(p, FIG12_STEP * alpha, duration=30.0, rate=20.0)
        lines.append(Line(rf'$\theta_m$, $C/\alpha$ = {ratio:g}', result.t, result.motor_angle,
                          ('theta_m', gain, ratio)))
    return Panel(
        name=f'fig12{letter}_step_response',
        title=f'Fig. 12({letter}): step response, K = {gain:g}, $T_m$ = '
        f'{base.motor_time_constant:g}, step $10\\alpha$ (exact simulation)',
        x_label='t [s]', y_label=r'$\theta_m$ [rad]', x_column='t [s]',
        y_column='theta_m [rad]', key_columns=('curve', 'K [1/s]', 'C/alpha [1/s]'),
        lines=tuple(lines), legend_loc='lower right')


def limit_cycle_figure(base: PlantParams = WORKED, duration: float = 200.0) -> Panel:
    """Ours: the DF-predicted and the exact (Δ(φ) = 1) limit cycle beside a long step response.

    Four half periods of the simulation after its sixth-last extremum, θm about the input; the
    exact cycle traced from the half-cycle solution (mirrored every half period), the DF one as
    θ̂m·cos(ωt), both started at the same peak.
    """
    alpha = base.backlash_half_width
    exact = [c for c in exact_limit_cycles(base).cycles if c.stable][0]
    predicted = [c for c in describing_limit_cycles(base).cycles if c.stable][0]
    step = FIG12_STEP * alpha
    run = step_response(base, step, duration, rate=200.0)
    start_cycle = half_cycles_from_events(run.events, alpha)[-6]
    start, sign = start_cycle.t_start, math.copysign(1.0, start_cycle.motor_start - step)
    span = 4.0 * exact.half_period
    window = (run.t >= start) & (run.t <= start + span)
    times = np.linspace(0.0, span, 801)
    phase = np.mod(times, 2.0 * exact.half_period)
    first = phase < exact.half_period
    shape = half_cycle_motor_angle(
        half_cycle(base, exact.normalised_amplitude),
        np.where(first, phase, phase - exact.half_period))
    exact_theta = sign * np.where(first, shape, -shape)
    df_theta = sign * predicted.motor_amplitude * np.cos(predicted.frequency * times)
    case = f'K = {base.velocity_constant:g}, $T_m$ = {base.motor_time_constant:g}, C = 0'
    return Panel(
        name='limit_cycle_comparison',
        title=f'Limit cycle ({case}): describing function vs exact vs simulation',
        x_label=r'$t - t_{peak}$ [s]', y_label=r'$\theta_m - \theta_i$ [rad]',
        x_column='t [s]', y_column='theta_m - theta_i [rad]', key_columns=('curve',),
        lines=(
            Line(rf'simulation, step $10\alpha$, from its peak at t = {start:.2f} s',
                 run.t[window] - start, run.motor_angle[window] - step, ('simulation',),
                 style='k-'),
            Line(rf'exact, $\Delta(\phi) = 1$: $\hat\theta_m$ = {exact.motor_amplitude:.4f} '
                 rf'rad, $\omega$ = {exact.frequency:.4f} rad/s', times, exact_theta,
                 ('exact',), style='C1--'),
            Line(rf'describing function: $\hat\theta_m$ = {predicted.motor_amplitude:.4f} '
                 rf'rad, $\omega$ = {predicted.frequency:.4f} rad/s', times, df_theta,
                 ('describing_function',), style='C0:'),
        ),
        hlines=(exact.motor_amplitude, -exact.motor_amplitude), legend_loc='lower center',
        y_limits=(-4.6, 3.6))


FIGURE_NAMES = (
    'fig05_loci', 'fig06a_frequency_response', 'fig06b_frequency_response',
    'fig06c_frequency_response', 'fig07a_peak', 'fig07b_peak_frequency', 'fig10a_decrement',
    'fig10b_half_period', 'fig12a_step_response', 'fig12b_step_response',
    'limit_cycle_comparison',
)


def all_figures() -> tuple[Panel, ...]:
    """Every panel of ``servo-backlash figures``, in the order of FIGURE_NAMES."""
    panels = (
        figure_5(),
        *(figure_6(r, letter) for r, letter in zip(FRICTION_RATIOS, 'abc', strict=True)),
        *figure_7(), *figure_10(),
        figure_12(4.0, 'a'), figure_12(2.0, 'b'),
        limit_cycle_figure(),
    )
    assert tuple(p.name for p in panels) == FIGURE_NAMES
    return panels
