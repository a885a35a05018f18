"""`sitl`: start a PX4-compatible emulated flight controller (`sitl run`), list its parameters."""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mtcommon.argparsing import HelpFormatter, add_deprecated, add_version, reader_left
from mtcommon.yamlio import ParamsError
from sitl.estimate import IDEAL, EstimateProfile, estimate_label, parse_estimate
from sitl.faults import Fault, load_scenario, parse_fault_spec, scenario_estimate
from sitl.mavlink.codec import MAV_PARAM_TYPE_INT32
from sitl.mavlink.link import PARTNERS, Address
from sitl.mavlink.params import load_param_table
from sitl.mavlink.server import TLOG_LINKS, PortInUseError, ServerOptions, SitlServer

log = logging.getLogger("sitl")


def _address(text: str) -> Address:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _port(text: str) -> int:
    if not text.isdigit() or not 0 < int(text) < 65536:
        raise argparse.ArgumentTypeError(f"expected a UDP port 1..65535, got {text!r}")
    return int(text)


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE with a finite number, got {text!r}")
    return name, number


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl", description=__doc__, formatter_class=HelpFormatter)
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", formatter_class=HelpFormatter,
                         help="run an emulated PX4 autopilot until SIGINT or SIGTERM",
                         description="Run an emulated PX4 autopilot. Ports follow PX4 SITL: the "
                         "offboard link listens on 14580+i and sends to 127.0.0.1:14540+i "
                         "(MAVSDK: udpin://0.0.0.0:14540+i), the GCS link listens on 18570+i and "
                         "sends to 127.0.0.1:14550. Each link talks to one partner and keeps it "
                         "(docs/sitl.md).")
    run.add_argument("-i", "--instance", type=int, default=0, help="instance i: system id i+1, "
                     "ports offset by i")
    run.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall "
                     "second (heartbeats stay at 1 Hz of wall-clock time)")
    run.add_argument("--fc", default="px4", help="flight-controller gain profile: px4, pd, or a "
                     "YAML file")
    run.add_argument("--airframe", default="hummingbird", help="the airframe (PX4's word for the "
                     "vehicle model): hummingbird, x500, or a YAML file")
    add_deprecated(run, "--vehicle", "--airframe")
    run.add_argument("--fault", action="append", default=[], metavar="SPEC",
                     help="a fault, repeatable: thrust_loss:rotor=3,efficiency=0.7[,onset_s=4,"
                     "ramp_s=2] | thrust_loss:paper_propeller=2,efficiency=0.7 | "
                     "attitude_bias:roll_rad=-0.14 | wind:north_m_s=2,gust_m_s=1")
    run.add_argument("--scenario", type=Path, help="a scenario: a short name from "
                     "params/scenarios/ (f1star) or a YAML file with a faults: list (and "
                     "optionally an estimate: profile)")
    run.add_argument("--estimate", metavar="PROFILE", help="what the controller and the "
                     "telemetry see: ideal (the truth), mocap, vision, gnss, or a profile file; "
                     "PROFILE@50ms adds an output delay (default: the scenario's, else ideal)")
    run.add_argument("--estimate-seed", type=int, help="the estimate's noise stream (default: "
                     "the instance number)")
    run.add_argument("--tlog", type=Path, help="record every MAVLink packet in and out of one "
                     "link here (--tlog-link), as a ground station records its tlog")
    run.add_argument("--tlog-link", choices=TLOG_LINKS, default="gcs",
                     help="the link --tlog records (gcs: what QGroundControl or MAVProxy on "
                     "the GCS link sees; offboard: the companion's link)")
    run.add_argument("--truth-log", type=Path, metavar="CSV",
                     help="write the ground truth beside the estimate here, per commander period "
                          "(as PX4 SIH's ULog holds vehicle_local_position_groundtruth)")
    run.add_argument("--bind", default="0.0.0.0", help="address to listen on")
    run.add_argument("--offboard-port", type=_port, help="offboard link local port (14580+i)")
    run.add_argument("--offboard-remote", type=_address, metavar="HOST:PORT",
                     help="offboard link destination (127.0.0.1:14540+i)")
    run.add_argument("--gcs-port", type=_port, help="GCS link local port (18570+i)")
    run.add_argument("--gcs-remote", type=_address, metavar="HOST:PORT",
                     help="GCS link destination (127.0.0.1:14550)")
    run.add_argument("--offboard-partner", choices=PARTNERS, default="remote",
                     help="remote: send only to --offboard-remote, as PX4 started with -t (a "
                     "companion listening there: MAVSDK udpin://0.0.0.0:14540+i); first: latch "
                     "the first sender, as PX4's stock SITL (a companion that dials in, e.g. "
                     "udpout://HOST:14580+i)")
    run.add_argument("--gcs-partner", choices=PARTNERS, default="first",
                     help="the same for the GCS link")
    run.add_argument("--signing-key", type=Path, metavar="FILE",
                     help="MAVLink 2 signing key file (PX4's 40 bytes: key + uint64 timestamp, "
                     "or 32 raw bytes, or 64 hex digits); if it exists signing is on, unsigned "
                     "input refused; SETUP_SIGNING writes it")
    run.add_argument("--link-delay-ms", type=float, default=0.0, metavar="D",
                     help="emulated latency of the offboard link, ms")
    run.add_argument("--link-jitter-ms", type=float, default=0.0, metavar="J",
                     help="the latency wanders within D +/- J ms, in order")
    run.add_argument("--link-seed", type=int, help="seed of the jitter (default: the instance)")
    run.add_argument("--link-delay-in", action="store_true",
                     help="delay what arrives on the offboard link as well (the same D +/- J)")
    run.add_argument("--param", action="append", default=[], type=_param, metavar="NAME=VALUE",
                     help="set a MAVLink parameter at start-up, repeatable, as PX4's `param set` "
                     "in its startup script (e.g. COM_OF_LOSS_T=2); `sitl params` lists them")
    run.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                     help="what the SITL logs on stderr")
    params = sub.add_parser("params", formatter_class=HelpFormatter,
                            help="list the MAVLink parameters with defaults and units")
    params.add_argument("--file", type=Path, help="another parameter table file (default: the "
                        "shipped params/mavlink.yaml)")
    return p


def _faults(specs: Sequence[str], scenario: Path | None) -> list[Fault]:
    faults = load_scenario(scenario) if scenario is not None else []
    faults.extend(parse_fault_spec(s) for s in specs)
    return faults


def _estimate(spec: str | None, scenario: Path | None) -> EstimateProfile:
    """--estimate wins over the scenario's `estimate:`; neither is the truth (ideal)."""
    if spec is None and scenario is not None:
        spec = scenario_estimate(scenario)
    return parse_estimate(spec) if spec is not None else IDEAL


async def _serve(o: ServerOptions) -> int:
    server = SitlServer(o)  # a bad key file raises KeyFileError, a ValueError: exit 2
    try:
        await server.start()
    except PortInUseError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    print(f"sitl: instance {o.instance}, system id {server.system_id}, vehicle "
          f"{server.vehicle.name}, fc {server.fc.name}, speed {o.speed:g}x", flush=True)
    partners = {"offboard": o.offboard_partner, "gcs": o.gcs_partner}
    for name, (port, remote) in o.ports.items():
        hint = (f"MAVSDK: udpin://0.0.0.0:{remote[1]}" if name == "offboard"
                else f"QGroundControl or mavproxy.py --master=udpin:0.0.0.0:{remote[1]}")
        whom = ("only" if partners[name] == "remote"
                else "until the first sender, then only to that one")
        print(f"sitl: {name} link listening on {o.bind}:{port}, sending {whom} to "
              f"{remote[0]}:{remote[1]} ({hint})", flush=True)
    if server.signing.active:
        print(f"sitl: MAVLink signing on (key {o.signing_key}): unsigned input refused",
              flush=True)
    elif o.signing_key is not None:
        print(f"sitl: MAVLink signing off until SETUP_SIGNING (it will write {o.signing_key})",
              flush=True)
    if o.link_delay_ms or o.link_jitter_ms:
        print(f"sitl: offboard link delay {o.link_delay_ms:g} +/- {o.link_jitter_ms:g} ms "
              f"{'each way' if o.link_delay_in else 'outgoing'}", flush=True)
    for fault in o.faults:
        print(f"sitl: fault {fault}", flush=True)
    if not o.estimate.ideal:
        print(f"sitl: estimate {estimate_label(o.estimate)} ({o.estimate.description})", flush=True)
    if o.tlog is not None:
        print(f"sitl: recording the {o.tlog_link} link's MAVLink to {o.tlog}", flush=True)
    cpu0 = time.process_time()
    await server.run(stop)
    # how well it kept its pace (a fleet on one machine reads this): simulated against wall time
    simulated, wall = server.pace()
    factor = simulated / wall if wall > 0 else 0.0
    cpu = time.process_time() - cpu0
    print(f"sitl: stopped: {simulated:.1f} s simulated in {wall:.1f} s of wall "
          f"time ({factor:.3f}x), lag behind the wall clock at most {1e3 * server.max_lag_s:.1f} "
          f"ms, {server.clock_resyncs} clock resyncs, {cpu:.1f} s of CPU", flush=True)
    for name, link in server.links.items():  # what the links kept out, for whoever looks
        partner = f"{link.remote[0]}:{link.remote[1]}" if link.latched else "none"
        print(f"sitl: {name} link: partner {partner}, {link.from_others} messages from other "
              f"senders, {sum(link.check.refused.values())} refused by signing, "
              f"{link.stale_setpoints} stale setpoints dropped ({server.stalls} stalls), "
              f"{link.delay_drops} packets dropped by the emulated delay", flush=True)
    return 0


def _params(path: Path | None) -> int:
    table = load_param_table(path)
    for name in table:
        spec = table.spec(name)
        kind = "int" if spec.param_type == MAV_PARAM_TYPE_INT32 else "float"
        ro = " (read-only)" if spec.readonly else ""
        print(f"{name:16} {kind:5} {spec.default:>10g} {spec.unit:5} {spec.description}{ro}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "params":
        try:
            return _params(args.file)
        except BrokenPipeError:  # the reader left (`sitl params | head`)
            return reader_left()
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        options = ServerOptions(
            instance=args.instance, speed=args.speed, fc=args.fc, vehicle=args.airframe,
            faults=_faults(args.fault, args.scenario), tlog=args.tlog,
            tlog_link=args.tlog_link, truth_log=args.truth_log, bind=args.bind,
            offboard_port=args.offboard_port, offboard_remote=args.offboard_remote,
            gcs_port=args.gcs_port, gcs_remote=args.gcs_remote,
            offboard_partner=args.offboard_partner, gcs_partner=args.gcs_partner,
            signing_key=args.signing_key, link_delay_ms=args.link_delay_ms,
            link_jitter_ms=args.link_jitter_ms, link_seed=args.link_seed,
            link_delay_in=args.link_delay_in,
            estimate=_estimate(args.estimate, args.scenario), estimate_seed=args.estimate_seed,
            param_values=args.param)
        return asyncio.run(_serve(options))
    except (ParamsError, FileNotFoundError, ValueError) as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
