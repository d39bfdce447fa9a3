"""Flights of worlds written with the fields a Disturbance had before the measurement had two
sources (one latency_s and four noise σ for the whole measured state): the old `indoor` and
`outdoor-light` presets spelled out, a latency-only world and a small Monte-Carlo. Their
fingerprints (tests/pinned.py's) were recorded in tests/data/old_meanings.json on the code before
the position source was added: such a world must keep flying bit for bit as it did
(tests/test_sensors.py). Rewritten once since (2026-12-25, `python tests/old_meanings.py --write`),
to record the full numerics fingerprint: on a machine of another fingerprint the old recording's
metrics held to their measured tolerance, and the code flew them bit for bit on the machine that
made them, so the new recording is the old meaning on this machine."""

from __future__ import annotations

import json
import math
from pathlib import Path

import quadsim
from quadsim.model.controllers import REGISTRY
from quadsim.model.disturbance import Turbulence

PATH = Path(__file__).resolve().parent / "data" / "old_meanings.json"
_GYRO = math.radians(0.014 * math.sqrt(500.0))
OLD_INDOOR = dict(noise_pos_m=0.0005, noise_vel_mps=0.005, noise_att_rad=math.radians(0.2), noise_rate_rps=_GYRO,
                  latency_s=0.005)
OLD_OUTDOOR_LIGHT = dict(turbulence=Turbulence("light"), noise_pos_m=0.02, noise_vel_mps=0.05,
                         noise_att_rad=math.radians(0.6), noise_rate_rps=_GYRO, latency_s=0.02)


def flight_cases() -> dict[str, quadsim.Scenario]:
    pd = REGISTRY["pd"].preset("report")
    se3 = REGISTRY["se3"].preset(None)
    diamond, circle = quadsim.make_trajectory("diamond"), quadsim.make_trajectory("circle")
    return {
        "pd/diamond/old-indoor": quadsim.Scenario(trajectory=diamond, gains=pd,
                                                  disturbance=quadsim.Disturbance(**OLD_INDOOR)),
        "pd/diamond/old-outdoor-light": quadsim.Scenario(trajectory=diamond, gains=pd,
                                                         disturbance=quadsim.Disturbance(**OLD_OUTDOOR_LIGHT)),
        "se3/circle/wind-latency-10ms": quadsim.Scenario(
            trajectory=circle, gains=se3, disturbance=quadsim.Disturbance(wind_mps=(1.0, 0.5, 0.0), latency_s=0.01)),
    }


MONTECARLO = quadsim.Scenario(trajectory=quadsim.DiamondHelix(), gains=quadsim.PDGains(),
                              disturbance=quadsim.Disturbance(**OLD_OUTDOOR_LIGHT))


def montecarlo_metrics(sc: quadsim.Scenario = MONTECARLO) -> list[dict]:
    from pinned import _metrics_dict

    return [_metrics_dict(m) for m in quadsim.montecarlo(sc, runs=4, seed=3, keep=1).metrics]


def compute() -> dict:
    from pinned import result_fingerprint

    flights = {name: result_fingerprint(quadsim.simulate(sc)) for name, sc in flight_cases().items()}
    return json.loads(json.dumps({"flights": flights, "montecarlo": montecarlo_metrics()}))


if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/old_meanings.py --write")
    from numerics import fingerprint

    from quadsim.runtime import limit_blas_threads

    limit_blas_threads()
    PATH.write_text(json.dumps({"environment": fingerprint(), **compute()}, indent=1, sort_keys=True) + "\n",
                    encoding="utf-8")
    print(f"wrote {PATH}")
