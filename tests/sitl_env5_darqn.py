"""The same Env-5 starts as ``px4_scenarios.py --env5-starts N`` flown in our own SITL: the DARQN on predicted
depth from the SITL's JPEG camera for 60 s each (the comparison in docs/px4.md).

``python tests/sitl_env5_darqn.py OUT.json N``
"""

from __future__ import annotations

import asyncio
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs_plugin.fly import FlyConfig, run_flight  # noqa: E402
from gcs_plugin.link import LinkConfig  # noqa: E402
from sim.sitl.vehicle import SitlConfig, SitlVehicle  # noqa: E402
from sim.stream.service import CameraStreamConfig, CameraStreamer  # noqa: E402


def main() -> int:
    out, n = Path(sys.argv[1]), int(sys.argv[2])
    runs = []
    for seed in range(n):
        v = SitlVehicle(SitlConfig(world="Env-5", seed=seed, api_port=14960, api_local_port=0, gcs_port=None)).start()
        cam = CameraStreamer(v, CameraStreamConfig(rtp_port=None, jpeg_url="jpeg+udp://127.0.0.1:5961",
                                                   width=320, height=240, fps=15)).start()
        try:
            cfg = FlyConfig(link=LinkConfig(url="udpin://0.0.0.0:14960"), video_url="jpeg+udp://0.0.0.0:5961",
                            policy="darqn", duration_s=60.0, ready_timeout_s=60.0)
            s = asyncio.run(run_flight(cfg))
            runs.append({"seed": seed, "start": v.start_pose, "summary": s.as_dict(), "load_1min": os.getloadavg()[0]})
        finally:
            cam.stop()
            v.stop()
        out.write_text(json.dumps({"runs": runs}, default=str, indent=1))
        print(f"sitl env5 start {seed}: {s.end_reason}, collisions {s.collisions}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
