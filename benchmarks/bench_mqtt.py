"""The ground link against mosquitto on loopback: sustained messages per second, latency from
`publish` in the companion to a subscriber, and a flight's setpoint jitter with and without it.
"""

from __future__ import annotations

import asyncio
import json
import tempfile
import time
from pathlib import Path

import aiomqtt
import numpy as np

from companion.flight.fly import FlightConfig, fly
from companion.flight.sitlproc import SitlProcess
from companion.ground.mqtt import GroundLink, MqttConfig
from companion.mission import load_mission
from tests.broker import mosquitto

ROOT = Path(__file__).resolve().parents[1]


async def _link_figures(port: int, n: int) -> dict[str, float]:
    cfg = MqttConfig(host="127.0.0.1", port=port, vehicle_id="bench", queue_size=n + 10)
    ground = GroundLink(cfg)
    arrivals: list[tuple[float, float]] = []  # (sent monotonic, received monotonic)

    async def listen(ready: asyncio.Event) -> None:
        async with aiomqtt.Client("127.0.0.1", port, identifier="bench-sub") as c:
            await c.subscribe(cfg.topic("telemetry"))
            ready.set()
            async for m in c.messages:
                raw = m.payload
                body = json.loads(raw.decode() if isinstance(raw, bytes | bytearray) else str(raw))
                arrivals.append((body["sent"], time.monotonic()))

    ready = asyncio.Event()
    sub = asyncio.create_task(listen(ready))
    await ready.wait()
    link = asyncio.create_task(ground.run())
    while ground.connects == 0:  # noqa: ASYNC110 - polling a counter in a benchmark
        await asyncio.sleep(0.01)
    # throughput: a burst of n telemetry messages
    start = time.monotonic()
    for _ in range(n):
        ground.publish("telemetry", {"sent": time.monotonic(), "position_m": [1.0, 2.0, -1.0]})
    while len(arrivals) < n and time.monotonic() - start < 60:  # noqa: ASYNC110
        await asyncio.sleep(0.01)
    burst = len(arrivals) / (time.monotonic() - start)
    # latency at a flight's pace: 50 Hz for 5 s
    arrivals.clear()
    for _ in range(250):
        ground.publish("telemetry", {"sent": time.monotonic(), "position_m": [1.0, 2.0, -1.0]})
        await asyncio.sleep(0.02)
    await asyncio.sleep(0.5)
    lat = np.array([(r - s) * 1e3 for s, r in arrivals])
    for t in (sub, link):
        t.cancel()
    await asyncio.gather(sub, link, return_exceptions=True)
    return {"burst_msgs_per_s": burst, "latency_ms_p50": float(np.percentile(lat, 50)),
            "latency_ms_p99": float(np.percentile(lat, 99)), "dropped": float(ground.dropped)}


def run(quick: bool = False) -> dict[str, float]:
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp, mosquitto(Path(tmp)) as broker:
        out.update(asyncio.run(_link_figures(broker.port, 2000 if quick else 20000)))
        print(f"mqtt on loopback: {out['burst_msgs_per_s']:.0f} messages/s sustained (QoS 0 "
              f"telemetry), latency publish -> subscriber p50 {out['latency_ms_p50']:.2f} ms, "
              f"p99 {out['latency_ms_p99']:.2f} ms at 50 Hz", flush=True)
        if quick:
            return out
        speed, instance = 2.5, 9
        sitl = SitlProcess.start(instance=instance, speed=speed,
                                 scenario=ROOT / "params" / "scenarios" / "f1star.yaml")
        mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
        try:
            for label, mqtt in (("without mqtt", None),
                                ("with mqtt", MqttConfig(host="127.0.0.1", port=broker.port,
                                                         telemetry_hz=20.0))):
                cfg = FlightConfig(url=f"udpin://0.0.0.0:{14540 + instance}", mission=mission,
                                   method="best", log_dir=Path(tmp), time_scale=speed, mqtt=mqtt)
                r = asyncio.run(fly(cfg, progress=lambda _s: None))
                key = label.replace(" ", "_")
                out[f"jitter_ms_p99_{key}"] = r.period_jitter_ms_p99
                print(f"  flight {label}: setpoint jitter p99 {r.period_jitter_ms_p99:.2f} ms "
                      f"(50 Hz of wall time), {r.mqtt_dropped} dropped", flush=True)
        finally:
            sitl.stop()
    return out
