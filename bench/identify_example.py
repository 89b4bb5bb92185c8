"""Write the recording of docs/cli.md's ``identify`` example: 15 s of the exact plant (K = 4,
T_m = 1, C = 1, α = 1, a 4 rad step at 0.5 s) at 1 kHz stamps jittered by ±0.2 ms, read
through a 12-bit encoder on each side with σ = 0.3 mrad (seed 3), laid out as the analysis
node records it (``test/cli/analyze_samples.write_recording``; needs rclpy).

Run: ``.venv/bin/python bench/identify_example.py servo.mcap`` then
``servo-backlash identify servo.mcap``.
"""

from __future__ import annotations

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'cli'))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'core'))

from analyze_samples import jittered_times, write_recording  # noqa: E402

from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT  # noqa: E402
from servo_backlash.core.model.simulate import simulate_at  # noqa: E402


def main() -> int:
    if len(sys.argv) != 2 or Path(sys.argv[1]).exists():
        print('usage: identify_example.py NEW_FILE.mcap (not over an existing file)',
              file=sys.stderr)
        return 2
    params = PlantParams(4.0, 1.0, 1.0, 1.0)
    inputs = ((0.5, 4.0),)
    times = jittered_times(15.0, 1000.0, seed=3)
    run = simulate_at(params, [t for t, _ in inputs], [v for _, v in inputs], times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, 3))
    write_recording(Path(sys.argv[1]), run, inputs=inputs)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
