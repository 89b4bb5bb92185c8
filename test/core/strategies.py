"""Hypothesis strategies shared by the simulation tests (test_simulate.py, test_kernel.py)."""

from __future__ import annotations

from hypothesis import strategies as st

from servo_backlash.core.model.params import PlantParams

params_strategy = st.builds(
    PlantParams,
    velocity_constant=st.floats(0.05, 30.0),
    motor_time_constant=st.floats(0.05, 5.0),
    coulomb_friction=st.one_of(st.just(0.0), st.floats(0.0, 5.0)),
    backlash_half_width=st.one_of(st.just(0.0), st.floats(0.0, 2.0)),
)
schedule_strategy = st.lists(
    st.tuples(st.floats(0.0, 8.0), st.floats(-20.0, 20.0)), min_size=1, max_size=5,
).map(sorted)
