"""`companion`: the companion's command line. It flies missions on a PX4-compatible flight
controller (`fly`, `demo`, `fleet`, `command`, `report`), checks them (`mission`), and runs the
offline stages behind the shipped models and gains (`dataset`, `train`, `predict-report`,
`models`, `tune`, `eval`, `sweep`, `px4-compare`)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from companion.modes import METHOD_CHOICES, fly_estimates
from mtcommon.argparsing import (
    HelpFormatter,
    RawDescriptionHelpFormatter,
    add_deprecated,
    add_version,
    check_required,
    reader_left,
)
from mtcommon.yamlio import FileError

if TYPE_CHECKING:
    from companion.ground.mqtt import MqttConfig

log = logging.getLogger("companion")


MISSION_HELP = ("a mission: a shipped one's name (paper-slalom, figure-8, ...: a wrong one lists "
                "them) or a file (YAML or QGroundControl .plan)")


def _parser(sub: Any, name: str, **kw: Any) -> argparse.ArgumentParser:
    """A subcommand whose help shows every option's default."""
    kw.setdefault("formatter_class", HelpFormatter)
    parser: argparse.ArgumentParser = sub.add_parser(name, **kw)
    return parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="companion", description=__doc__, formatter_class=HelpFormatter)
    add_version(p)
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                   help="what the companion logs on stderr")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_add_dataset, _add_train, _add_predict_report, _add_eval, _add_tune, _add_sweep,
                _add_mission, _add_fly, _add_command, _add_fleet, _add_demo, _add_report,
                _add_px4_compare, _add_models):
        add(sub)
    return p


def _add_dataset(sub: Any) -> None:
    d = _parser(sub, "dataset", help="fly training references under training faults (SITL "
                "batch), or make a dataset from flights flown (--from-log)")
    d.add_argument("--spec", type=Path,
                   help="a dataset spec: tasks (faults) and trajectories: a shipped one's name "
                   "(params/datasets/: paper-table1, broad, ...) or a file")
    add_deprecated(d, "--faults", "--spec")
    d.add_argument("--from-log", type=Path, nargs="+", metavar="LOG",
                   help="instead of --spec: the companion's flight logs (.csv) and PX4 ULogs "
                   "(.ulg, Offboard stretches) of a vehicle, for `train --init` (docs/learning.md)")
    d.add_argument("--task", help="with --from-log: one task name for all logs (default: per "
                   "vehicle and fault of a flight log, per file of a ULog)")
    d.add_argument("--rate", type=float, default=20.0,
                   help="with --from-log: the sample rate (Hz) ULogs are resampled at (flight "
                   "logs keep their own)")
    d.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    d.add_argument("--fc", help="override the spec's flight-controller profile (px4, pd)")
    d.add_argument("--airframe", help="override the spec's airframe (hummingbird, x500, a file), "
                   "as `sitl run --airframe`")
    add_deprecated(d, "--vehicle", "--airframe")
    d.add_argument("--seed", type=int, help="override the spec's seed")


def _add_train(sub: Any) -> None:
    t = _parser(sub, "train", help="meta-train a model on a dataset (needs the train extra)")
    t.add_argument("--data", type=Path, required=True, help="a dataset directory")
    t.add_argument("--out", type=Path, required=True, help="model directory, e.g. params/models/NAME")
    t.add_argument("--features", default="paper", help="feature set (paper, paper_residual, state, ...)")
    t.add_argument("--mode", default="gradient", choices=["gradient", "closed_form", "pretrain"],
                   help="gradient = MAML (the paper), closed_form = meta-learned ridge last layer, "
                   "pretrain = multi-task baseline")
    t.add_argument("--first-order", action="store_true", help="first-order MAML")
    t.add_argument("--iterations", type=int, help="override params/learning.yaml")
    t.add_argument("--config", type=Path, help="another learning.yaml")
    t.add_argument("--seed", type=int, help="override the config's seed")
    t.add_argument("--hidden", type=_widths, metavar="W,W,...",
                   help="hidden-layer widths instead of the config's (e.g. 40,40; 'none': a "
                        "linear model, adapted whole)")
    t.add_argument("--init", help="fine-tune: start from this model (a shipped name or a "
                   "directory; its feature set, mode and normalization are kept) and meta-train "
                   "on --data, e.g. a dataset of your vehicle's flights (dataset --from-log)")


def _add_predict_report(sub: Any) -> None:
    r = _parser(sub, "predict-report", help="one-step and 5-step prediction errors of every "
                "predictor on the held-out test faults (needs the train extra)")
    r.add_argument("--data", type=Path, help="a training dataset directory: train every "
                   "predictor on it and score them on the held-out test faults")
    r.add_argument("--flights", type=Path, help="instead of --data: score --models, no "
                   "training, on this dataset's flights, e.g. your vehicle's (dataset --from-log)")
    r.add_argument("--models", help="with --flights: comma-separated models (shipped names or "
                   "directories)")
    r.add_argument("--features", default="paper,state", help="comma-separated feature sets")
    r.add_argument("--iterations", type=int, help="override params/learning.yaml")
    r.add_argument("--out", type=Path, default=Path("out/prediction"),
                   help="directory of prediction.md and prediction.json")
    r.add_argument("--only", help="comma-separated scenario names (default: F1*, F2*, bias-0.14)")
    add_deprecated(r, "--scenarios", "--only")
    r.add_argument("--estimate", default="ideal", help="the estimate profile the test flights are "
                   "recorded through (ideal: the truth; mocap, vision, gnss, a file, NAME@50ms)")


def _add_eval(sub: Any) -> None:
    e = _parser(sub, "eval", help="the paper's table and the ablations: closed-loop runs of "
                "every variant on the test scenarios (SITL batch mode, deterministic)")
    e.add_argument("--scenarios", help="a scenarios file (default: params/eval/scenarios.yaml)")
    e.add_argument("--only", help="comma-separated scenario names")
    e.add_argument("--fc", default="pd,px4", help="comma-separated FC profiles (pd, px4)")
    e.add_argument("--variants", help="comma-separated variants (default: all of "
                   "params/eval/variants.yaml)")
    e.add_argument("--runs", type=int, default=8, help="perturbed starts per row (median, worst)")
    e.add_argument("--seed", type=int, default=0, help="seed of the perturbed starts")
    e.add_argument("--estimate", default="ideal", help="comma-separated estimate profiles the "
                   "autopilot and the Tracker fly on: ideal (the truth), mocap, vision, gnss, a "
                   "file; NAME@50ms adds an output delay (deviations are always measured on the "
                   "truth)")
    e.add_argument("--relearn-delay-steps", type=int, default=0, metavar="N",
                   help="install a relearned model N setpoint steps after the monitor asked "
                   "for it (0: in line, before that step's command; 1: as `companion fly` "
                   "does, the model from its worker looked for from the next step on)")
    e.add_argument("--fc-gains", metavar="KEY=VALUE,...", help="the vehicles fly these FC "
                   "gains instead of the profile's (params/fc/ keys, e.g. velocity_p_z=6 for "
                   "MPC_Z_VEL_P_ACC 6); the models and methods stay the ones made for the "
                   "profile: a vehicle tuned otherwise")
    e.add_argument("--workers", type=int, help="processes (default: one per CPU)")
    e.add_argument("--json", type=Path, help="write the rows as JSON here")
    e.add_argument("--plots", type=Path, help="write the figures into this directory")


def _add_tune(sub: Any) -> None:
    u = _parser(sub, "tune", help="choose every variant's gains on the tuning set "
                "(params/eval/tuning.yaml; training missions and faults only)")
    u.add_argument("--fc", default="pd,px4", help="comma-separated FC profiles")
    u.add_argument("--variants", help="comma-separated variants (default: all that have gains)")
    u.add_argument("--tuning", help="another tuning set file")
    u.add_argument("--workers", type=int, default=2, help="processes")
    u.add_argument("--estimate", default="ideal", help="comma-separated estimate profiles to "
                   "tune under (ideal, mocap, vision, ...); gains tuned on a profile are kept as "
                   "VARIANT@PROFILE and used by eval and sweeps flown on it")
    u.add_argument("--out", type=Path, help="the gains file to write (default: "
                   "params/tuned-gains.yaml)")


def _add_sweep(sub: Any) -> None:
    sw = _parser(sub, "sweep", help="Monte-Carlo closed-loop runs over a grid of drawn faults, "
                 "missions, FC profiles and variants (process pool or Ray); resumable",
                 description="Fly every run of a grid file (params/sweeps/*.yaml) in the "
                 "SITL batch mode and write one row per run to DIR/runs.parquet (or .csv), "
                 "a summary per fault family and variant (DIR/summary.md, .json) and the "
                 "distributions (DIR/plots/). Interrupted, the same command resumes.")
    sw.add_argument("--grid", type=Path, required=True, help="the grid file")
    sw.add_argument("--out", type=Path, required=True, help="the sweep's directory")
    sw.add_argument("--workers", type=int, help="processes, or Ray CPUs with --ray local "
                    "(default: one per CPU)")
    sw.add_argument("--ray", metavar="ADDRESS", help="run on Ray: `local` starts a Ray instance "
                    "on this machine; else a cluster address for ray.init (auto, ray://HOST:10001)")
    sw.add_argument("--format", choices=["parquet", "csv"], help="the table format (default: "
                    "parquet if pyarrow is installed, else csv)")
    sw.add_argument("--no-plots", action="store_true", help="skip the distribution figures")


def _add_mission(sub: Any) -> None:
    mi = _parser(sub, "mission", help="check, plot or describe mission files")
    mi_sub = mi.add_subparsers(dest="mission_command", required=True)
    mc = _parser(mi_sub, "check", help="validate a mission (YAML or QGroundControl .plan) "
                 "against the ground, the fence, its obstacles and the vehicle's limits")
    mc.add_argument("file", type=Path, help=MISSION_HELP)
    _check_arguments(mc)
    mp = _parser(mi_sub, "plot", help="draw a mission's path, altitude and speed")
    mp.add_argument("file", type=Path, help="a shipped mission's name or a mission file")
    mp.add_argument("--out", type=Path, help="PNG to write (default: next to the mission; "
                    "NAME.png here for a shipped mission given by name)")
    _parser(mi_sub, "schema", help="print the mission JSON Schema (for editor completion)")


def _add_fly(sub: Any) -> None:
    from companion.flight.supervisor import exit_code_table

    f = _parser(sub, "fly", help="fly a mission on a PX4-compatible flight controller",
                formatter_class=RawDescriptionHelpFormatter,
                epilog="exit codes (code, kind, safe action commanded, meaning):\n"
                + exit_code_table() + "\n\nEvery ending after arming is also published "
                "on the ground link as an `ended` event with its kind and reason.")
    f.add_argument("mission", type=Path, help=MISSION_HELP)
    _check_arguments(f)
    f.add_argument("--url", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL")
    f.add_argument("--method", default="best", choices=METHOD_CHOICES,
                   help="none: uncorrected; paper: the method as published; rule: the "
                   "non-learned rule (no_predictor, tuned gains); best: the product")
    f.add_argument("--model", type=Path, help="model artifact (default: the shipped one)")
    f.add_argument("--fc", default="px4", choices=["px4", "pd"],
                   help="which tuned gains: px4 for PX4 and its SITL, pd for the paper-like one")
    f.add_argument("--estimate", default="ideal", choices=fly_estimates(),
                   help="the state estimate the vehicle flies on: a motion-capture room, "
                   "visual-inertial or RTK-grade (about a centimetre), ordinary GNSS, PX4's "
                   "EKF2 on RTK-grade GNSS as measured on PX4 SIH (px4-sih); flies "
                   "the gains tuned under it (params/tuned-gains.yaml METHOD@PROFILE), else "
                   "those tuned on the true state (ideal)")
    add_deprecated(f, "--fc-profile", "--fc")
    f.add_argument("--log", type=Path, default=Path("logs"), help="flight log directory")
    f.add_argument("--vehicle", default="vehicle", help="vehicle name for the log")
    f.add_argument("--fault-label", default="none",
                   help="a label for the log's name (the faults themselves are the SITL's --fault)")
    add_deprecated(f, "--fault", "--fault-label")
    f.add_argument("--speed", type=float, default=1.0,
                   help="simulated seconds per wall second, the SITL's --speed (1: real time)")
    add_deprecated(f, "--time-scale", "--speed")
    f.add_argument("--allow-uncorrected", action="store_true",
                   help="fly without correction if the model cannot be loaded")
    f.add_argument("--json", type=Path, help="write the flight's figures here (JSON)")
    f.add_argument("--corridor-m", type=float, metavar="M",
                   help="hold when the vehicle strays this far from the path (default: "
                        "flight.corridor_m in params/companion.yaml, 1 m)")
    f.add_argument("--mqtt", metavar="HOST[:PORT]", help="publish state and events to this broker")
    f.add_argument("--mqtt-commands", action="store_true",
                   help="obey hold, land and abort on {prefix}/v1/{vehicle}/cmd")
    _mqtt_arguments(f)


def _add_command(sub: Any) -> None:
    co = _parser(sub, "command", help="send a ground command (hold, land, abort) to a vehicle "
                 "flying with --mqtt-commands, and print its answer")
    co.add_argument("name", choices=["hold", "land", "abort"])
    co.add_argument("--mqtt", metavar="HOST[:PORT]", required=True, help="the broker")
    co.add_argument("--vehicle", required=True, help="the vehicle's name (its --vehicle)")
    co.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the answer")
    _mqtt_arguments(co)


def _add_fleet(sub: Any) -> None:
    fl = _parser(sub, "fleet", help="N SITL+companion pairs on this machine flying a mission "
                 "at once, in real time", description="Start N `sitl run --instance k` "
                 "and N `companion fly` processes with their ports (MAVSDK udpin 14540+k), "
                 "fly them at once and report each vehicle's figures, its companion's "
                 "setpoint jitter and its SITL's pace.")
    fl.add_argument("--n", type=int, required=True, help="number of vehicles")
    fl.add_argument("--mission", type=Path, required=True, help="the mission every vehicle "
                    "flies: a shipped mission's name or a mission file")
    fl.add_argument("--faults", type=Path, help="per-vehicle faults (vehicles: [{faults: [...]}]; "
                    "cycled; default: none)")
    fl.add_argument("--method", default="best", choices=METHOD_CHOICES,
                    help="what every companion flies (as `companion fly --method`)")
    fl.add_argument("--fc", default="px4", choices=["px4", "pd"],
                    help="the SITLs' controller and the companions' tuned gains")
    add_deprecated(fl, "--fc-profile", "--fc")
    fl.add_argument("--first-instance", type=int, default=1, help="instance of vehicle 0 "
                    "(10 is skipped: its MAVSDK port is the GCS port 14550)")
    fl.add_argument("--speed", type=float, default=1.0, help="SITL speed factor (1: real time)")
    fl.add_argument("--out", type=Path, default=Path("out/fleet"), help="logs and figures")
    fl.add_argument("--mqtt", metavar="HOST[:PORT]", help="each companion publishes here under "
                    "its vehicle id")
    fl.add_argument("--mqtt-prefix", default="meta-tracking", help="topic prefix")


def _add_demo(sub: Any) -> None:
    dm = _parser(sub, "demo", help="the main job: the bundled SITL under a fault (F1*: rotor "
                 "3 at 70 %% thrust), the paper's mission flown uncorrected, with the "
                 "paper's method, with the non-learned rule and with best")
    dm.add_argument("--out", type=Path, default=Path("out/demo"), help="the table, figures and logs")
    dm.add_argument("--speed", type=float, default=3.0, help="SITL speed factor")
    # the defaults are the demo's own (companion/flight/demo.py), said here in the help
    dm.add_argument("--instance", type=int, help="SITL instance (PX4 SITL ports: "
                    "MAVSDK on 14540+i; default: 7, away from a real SITL's 0)")
    dm.add_argument("--scenario", help="fault scenario: a short name from "
                    "params/scenarios/ (f1star, f2star-midflight, ...: a wrong one lists them) "
                    "or a scenario file (default: f1star)")
    dm.add_argument("--mission", help="a shipped mission's name or a mission file (default: "
                    "paper-slalom)")
    dm.add_argument("--methods", help="comma-separated methods to fly, in order (default: "
                    "none,paper,rule,best)")


def _add_report(sub: Any) -> None:
    rp = _parser(sub, "report", help="a summary and the paper's kind of figures from a flight log")
    rp.add_argument("log", type=Path)
    rp.add_argument("--out", type=Path, help="PNG (default: next to the log)")


def _add_px4_compare(sub: Any) -> None:
    pc = _parser(sub, "px4-compare", help="the sim-to-real gap: the same missions, methods and "
                 "faults flown on PX4 SIH and on our SITL, scored on each one's ground truth")
    pc.add_argument("--autopilots", default="px4-stock,px4-rtk,sitl",
                    help="px4-stock (PX4's GNSS), px4-rtk (RTK-grade GNSS), sitl (ours)")
    pc.add_argument("--conditions", default="all",
                    help="'all' or a |-separated list of condition names (docs/px4.md)")
    pc.add_argument("--methods", default="none,paper,rule,best", help="comma-separated methods")
    pc.add_argument("--runs", type=int, default=3, help="flights per cell (the median is shown)")
    pc.add_argument("--mission", default="paper-slalom",
                    help="a shipped mission's name or a mission file")
    pc.add_argument("--instance", type=int, default=0, help="PX4 and SITL instance (0..9)")
    pc.add_argument("--px4-sih", type=Path, help="the px4-sih script (default: $PX4_SIH, else "
                    "shared/px4-sih/px4-sih beside a parent folder)")
    pc.add_argument("--sitl-args", default="", help="more `sitl run` arguments, e.g. "
                    "'--estimate vision'")
    pc.add_argument("--model", type=Path, help="the model `best` flies (`fly --model`; default: "
                    "the shipped one), e.g. one fine-tuned on your flights (train --init)")
    pc.add_argument("--keep", type=Path, help="keep the flight logs and truth files in this "
                    "directory (for `dataset --from-log`); default: removed at the end")
    pc.add_argument("--out", type=Path, default=Path("out/px4-compare.md"), help="the table")


def _add_models(sub: Any) -> None:
    m = _parser(sub, "models", help="rebuild the shipped models (params/models.yaml)")
    m.add_argument("action", choices=["rebuild", "list"])
    m.add_argument("--only", help="comma-separated model names")
    m.add_argument("--work", type=Path, default=Path("out/datasets"), help="where datasets go")


def _dataset(args: argparse.Namespace) -> int:
    from companion.learning.dataset import generate, load_spec
    from mtcommon.data import resolve

    if (args.spec is None) == (args.from_log is None):
        raise ValueError("dataset: give exactly one of --spec (fly a spec in the SITL) or "
                         "--from-log (flights flown)")
    if args.from_log is not None:
        from companion.learning.logdata import dataset_from_logs

        ds = dataset_from_logs(args.from_log, name=args.out.name, task=args.task, rate_hz=args.rate)
        ds.save(args.out)
        for line in ds.meta["cut"]:
            print(f"companion: {line}", file=sys.stderr)
        print(f"companion: dataset {args.out.name}: {len(ds.meta['tasks'])} task(s), "
              f"{ds.n_flights} stretches, {ds.meta['simulated_s']:.0f} s of flight from "
              f"{len(args.from_log)} log(s) -> {args.out}")
        return 0
    spec = load_spec(resolve("datasets", args.spec))
    ds = generate(spec, fc=args.fc, vehicle=args.airframe, seed=args.seed)
    ds.save(args.out)
    print(f"companion: dataset {spec.name}: {len(spec.tasks)} tasks, {ds.n_flights} flights, "
          f"{ds.meta['simulated_s']:.0f} simulated s, fc {ds.meta['fc']} -> {args.out}")
    return 0


def _model_path(name: str) -> Path:
    """A model given by directory, else by a shipped model's name (params/models/NAME)."""
    from mtcommon.data import data_path

    given = Path(name)
    return given if given.exists() else data_path(Path("params/models") / given)


def _widths(text: str) -> tuple[int, ...]:
    """`--hidden`: comma-separated layer widths, or none (a linear model)."""
    from companion.learning.config import hidden_problem

    if text.strip().lower() in ("none", ""):
        return ()
    try:
        widths = [int(w) for w in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected widths like 40,40, or none") from None
    problem = hidden_problem(widths)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r}: {problem}")
    return tuple(widths)


def _train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from companion.learning.config import load_learning_config
    from companion.learning.dataset import load_dataset
    from companion.learning.training import train_model

    cfg = load_learning_config(args.config)
    if args.first_order:
        cfg = replace(cfg, first_order=True)
    if args.seed is not None:
        cfg = replace(cfg, seed=args.seed)
    if args.hidden is not None:
        cfg = replace(cfg, hidden=args.hidden)
    ds = load_dataset(args.data)
    init, init_from = None, None
    if args.init is not None:
        from companion.learning.model import load_model

        init_from = _model_path(args.init)
        init = load_model(init_from)
        args.features, args.mode = init.features.name, init.adaptation.mode
    model = train_model(ds, cfg, features=args.features, mode=args.mode,
                        iterations=args.iterations, progress=sys.stderr.isatty(), init=init,
                        init_from=None if init_from is None else str(init_from))
    model.save(args.out)
    for line in ds.cleaning:
        print(f"companion: dataset cleaning: {line}", file=sys.stderr)
    print(f"companion: {args.mode} model on {args.features} features -> {args.out} "
          f"(validation loss after adaptation {model.meta['metrics']['validation_adapted']:.4f})")
    return 0


def _report(args: argparse.Namespace) -> int:
    from companion.learning.config import load_learning_config
    from companion.learning.dataset import load_dataset
    from companion.learning.report import markdown, prediction_report, verdicts, write_report

    if (args.data is None) == (args.flights is None):
        raise ValueError("predict-report: give exactly one of --data (train and score on the "
                         "test faults) or --flights with --models (score trained models)")
    if args.flights is not None:
        return _report_flights(args)
    ds = load_dataset(args.data)
    rows = prediction_report(ds, load_learning_config(), feature_sets=args.features.split(","),
                             iterations=args.iterations,
                             scenarios=args.only.split(",") if args.only else None,
                             progress=sys.stderr.isatty(), estimate=args.estimate)
    write_report(rows, args.out)
    print(markdown(rows))
    for v in verdicts(rows):
        print(f"NOT BEATEN: {v}")
    print(f"companion: wrote {args.out}/prediction.md and prediction.json")
    return 0


def _report_flights(args: argparse.Namespace) -> int:
    from companion.learning.config import load_learning_config
    from companion.learning.dataset import load_dataset
    from companion.learning.model import load_model
    from companion.learning.report import flights_report, markdown, write_report

    if not args.models:
        raise ValueError("predict-report --flights: name the models to score with --models "
                         "(e.g. broad-state-px4,out/my-model)")
    models = {name: load_model(_model_path(name)) for name in args.models.split(",")}
    rows = flights_report(load_dataset(args.flights), models, k=load_learning_config().support)
    write_report(rows, args.out)
    print(markdown(rows))
    print(f"companion: wrote {args.out}/prediction.md and prediction.json")
    return 0


def _models(args: argparse.Namespace) -> int:
    from companion.learning.shipped import list_models, rebuild

    if args.action == "list":
        for line in list_models():
            print(line)
        return 0
    rebuild(args.work, only=args.only.split(",") if args.only else None)
    return 0


def _gain_changes(text: str | None) -> dict[str, float]:
    """`velocity_p_z=6,position_p_z=1.2` as a mapping; the keys are checked by the evaluator."""
    out: dict[str, float] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        key, _, value = item.partition("=")
        try:  # no "=" leaves the value empty: not a number either
            out[key.strip()] = float(value)
        except ValueError:
            raise SystemExit(f"companion eval: --fc-gains: expected KEY=VALUE, got {item!r}") from None
    return out


def _eval(args: argparse.Namespace) -> int:
    import time

    from companion.evaluation.evaluate import evaluate, format_table, write_json
    from companion.evaluation.targets import checks, format_checks

    start = time.perf_counter()
    rows, traces = evaluate(scenarios_path=args.scenarios,
                            scenarios=args.only.split(",") if args.only else None,
                            fcs=args.fc.split(","),
                            variants=args.variants.split(",") if args.variants else None,
                            runs=args.runs, seed=args.seed, workers=args.workers,
                            estimates=args.estimate.split(","),
                            relearn_delay_steps=args.relearn_delay_steps,
                            fc_gains=_gain_changes(args.fc_gains))
    print(format_table(rows))
    print()
    print(format_checks(checks(rows)))
    if args.json:
        write_json(rows, args.json)
        print(f"companion: wrote {args.json}")
    if args.plots:
        from companion.evaluation.plots import write_figures

        written = write_figures(traces, args.plots)
        print(f"companion: wrote {len(written)} figures into {args.plots}")
    print(f"companion: evaluation took {time.perf_counter() - start:.0f} s")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import signal

    from companion.sweep.run import SweepError, sweep
    from companion.sweep.summary import format_summary

    # SIGTERM (a batch scheduler's stop) ends the sweep as Ctrl-C does: the chunks written stay
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        r = sweep(args.grid, args.out, workers=args.workers, ray_address=args.ray,
                  fmt=args.format, plots=not args.no_plots,
                  progress=lambda s: print(s, flush=True))
    except KeyboardInterrupt:
        print(f"companion: sweep interrupted; the chunks finished are kept in {args.out}/chunks: "
              "run the same command again to resume", file=sys.stderr)
        return 130
    except SweepError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return 2
    print(format_summary(r.stats, f"Sweep {r.plan.name}: {len(r.rows)} runs", r.pairs, r.losses))
    print(f"companion: {r.flown} chunks flown in {r.seconds:.1f} s ({r.runs_per_s:.1f} runs/s), "
          f"{r.resumed} resumed" + (f", {len(r.reflown)} damaged and flown again "
                                    f"({', '.join(r.reflown)})" if r.reflown else "")
          + f"; wrote {r.table}, {r.out / 'summary.md'}")
    return 0


def _tune(args: argparse.Namespace) -> int:
    from companion.config import tuned_gains_path
    from companion.evaluation.tuning import load_tuning_set, tune, write_tuned
    from companion.evaluation.variants import load_variants

    known = load_variants()
    names = args.variants.split(",") if args.variants else [
        n for n, v in known.items() if v.method != "none"]
    ts = load_tuning_set(args.tuning)
    results = tune(args.fc.split(","), names, tuning_path=args.tuning, workers=args.workers,
                   estimates=tuple(args.estimate.split(",")))
    out = args.out or tuned_gains_path()
    write_tuned(results, out, args.tuning or "params/eval/tuning.yaml", len(ts.flights),
                len(ts.grid))
    print(f"companion: wrote {out}")
    return 0


def _check_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airframe", default="hummingbird",
                   help="whose speed, acceleration and distance limits apply "
                   "(params/mission-limits.yaml; hummingbird is the SITL's vehicle)")
    p.add_argument("--strict", action="store_true",
                   help="refuse .plan items that are otherwise skipped with a warning "
                   "(camera, gimbal, ROI, other DO_* commands)")


def _mission_file(given: Path) -> Path:
    """A mission argument: a shipped mission by name (missions/NAME.yaml, where the data locator
    finds it) or a path; FileNotFoundError listing the shipped ones for a name that is neither."""
    from mtcommon.data import resolve

    return resolve("missions", given)


def _mission(args: argparse.Namespace) -> int:
    import json

    from companion.mission import Mission
    from companion.missioncheck import load_checked

    if args.mission_command == "schema":
        print(json.dumps(Mission.model_json_schema(), indent=2))
        return 0
    given = args.file
    args.file = _mission_file(given)
    if args.mission_command == "check":
        checked = load_checked(args.file, vehicle=args.airframe, strict=args.strict)
        mission, rep = checked.mission, checked.report
        for w in rep.warnings:
            print(f"companion: warning: {w}", file=sys.stderr)
        print(f"companion: {args.file}: mission {mission.name!r} is valid for the {args.airframe}: "
              f"{len(mission.segments)} segments, {rep.duration_s:.1f} s, end action "
              f"{mission.end_action}")
        for s in rep.segments:
            if s.kind == "hold":
                print(f"  segment {s.index}: hold {s.duration_s:.1f} s")
            else:
                print(f"  segment {s.index}: {s.length_m:.2f} m in {s.duration_s:.2f} s, average "
                      f"{s.average_m_s:.2f} m/s, peak {s.peak_m_s:.2f} m/s")
        return 0
    from companion.mission import load_mission
    from companion.plan import import_plan

    mission = import_plan(args.file).mission if args.file.suffix == ".plan" else load_mission(args.file)
    from companion.evaluation.plots import write_mission_figure

    out = args.out or (args.file.with_suffix(".png") if args.file == given
                       else Path(f"{args.file.stem}.png"))
    write_mission_figure(mission, out)
    print(f"companion: wrote {out}")
    return 0


def _fly(args: argparse.Namespace) -> int:
    import asyncio
    import signal

    from companion.flight.fly import FlightConfig, FlightEnded, FlightResult, fly
    from companion.missioncheck import load_checked

    # an invalid or dangerous mission is refused before anything connects
    checked = load_checked(_mission_file(args.mission), vehicle=args.airframe, strict=args.strict)
    for w in checked.report.warnings:
        print(f"companion: warning: {w}", file=sys.stderr)
    mission = checked.mission
    mqtt = _mqtt_config(args, commands=args.mqtt_commands) if args.mqtt else None
    cfg = FlightConfig(url=args.url, mission=mission, method=args.method, model=args.model,
                       fc_profile=args.fc, log_dir=args.log, vehicle=args.vehicle,
                       fault=args.fault_label, time_scale=args.speed,
                       allow_uncorrected=args.allow_uncorrected, mqtt=mqtt,
                       airframe=args.airframe, corridor_m=args.corridor_m,
                       estimate=args.estimate)
    if args.corridor_m is not None and not 0.1 <= args.corridor_m <= 100.0:
        raise ValueError(f"--corridor-m must lie in [0.1, 100] m, got {args.corridor_m}")

    async def flight() -> FlightResult:
        # SIGTERM (a container stop, systemd) cancels the flight, which commands Hold first
        task = asyncio.current_task()
        assert task is not None
        asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, task.cancel)
        return await fly(cfg, progress=lambda s: print(f"companion: {s}", flush=True))

    try:
        r = asyncio.run(flight())
    except FlightEnded as exc:  # in a safe state, or under outside control: see the table
        print(f"companion: {exc}", file=sys.stderr)
        return exc.exit_code
    except (asyncio.CancelledError, KeyboardInterrupt):  # before arming: nothing was flying
        print("companion: stopped by a signal before take-off", file=sys.stderr)
        return 143
    if args.json:
        import dataclasses
        import json

        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(dataclasses.asdict(r), default=str, indent=1) + "\n")
    if r.steps == 0:
        print(f"companion: {mission.name}: ended by {r.ended_by} before the mission; no flight log")
        return 0
    print(f"companion: {mission.name} with {r.method}: average deviation {r.avg_dev_cm:.2f} cm, "
          f"max {r.max_dev_cm:.2f} cm, tracking error {r.track_err_cm:.2f} cm, {r.relearns} "
          f"relearns, setpoint period jitter p99 {r.period_jitter_ms_p99:.2f} ms; log {r.log}")
    return 0


def _mqtt_arguments(p: argparse.ArgumentParser) -> None:
    """The broker and command-signing options `fly` and `command` share."""
    p.add_argument("--mqtt-prefix", default="meta-tracking", help="topic prefix")
    p.add_argument("--mqtt-user", help="broker user name")
    p.add_argument("--mqtt-password-env", metavar="VAR",
                   help="environment variable holding the broker password")
    p.add_argument("--mqtt-tls", action="store_true", help="TLS to the broker")
    p.add_argument("--mqtt-ca", help="CA certificate file for TLS")
    key = p.add_mutually_exclusive_group()
    key.add_argument("--mqtt-key-file", metavar="FILE",
                     help="shared HMAC-SHA256 key for commands (only signed ones are obeyed)")
    key.add_argument("--mqtt-key-env", metavar="VAR",
                     help="environment variable holding the shared command key")


def _mqtt_config(args: argparse.Namespace, commands: bool) -> MqttConfig:
    import os

    from companion.ground.commands import read_key
    from companion.ground.mqtt import MqttConfig

    host, _, port = args.mqtt.partition(":")
    if port and not port.isdigit():
        raise ValueError(f"--mqtt {args.mqtt}: the port must be a number")
    password = os.environ.get(args.mqtt_password_env) if args.mqtt_password_env else None
    if args.mqtt_password_env and password is None:
        raise ValueError(f"--mqtt-password-env: {args.mqtt_password_env} is not set")
    return MqttConfig(host=host, port=int(port or 1883), prefix=args.mqtt_prefix,
                      vehicle_id=args.vehicle, username=args.mqtt_user, password=password,
                      tls=args.mqtt_tls, ca_file=args.mqtt_ca, commands=commands,
                      key=read_key(args.mqtt_key_file, args.mqtt_key_env))


def _command(args: argparse.Namespace) -> int:
    import asyncio

    from companion.ground.publish import send_command

    answer = asyncio.run(send_command(_mqtt_config(args, commands=False), args.name, args.wait))
    print(f"companion: {args.name} to {args.vehicle} (seq {answer.seq}): {answer.text}")
    return 0 if answer.accepted else 1


def _fleet(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from companion.fleet import FleetConfig, check_fleet, fly_fleet, format_fleet, load_fleet_faults

    cfg = FleetConfig(n=args.n, mission=_mission_file(args.mission),
                      faults=load_fleet_faults(args.faults) if args.faults else ((),),
                      method=args.method, fc_profile=args.fc,
                      first_instance=args.first_instance, speed=args.speed, out=args.out,
                      mqtt=args.mqtt, mqtt_prefix=args.mqtt_prefix)
    results = fly_fleet(cfg, progress=lambda s: print(f"companion {s}", flush=True))
    print(format_fleet(results))
    path = args.out / "fleet.json"
    path.write_text(json.dumps({"vehicles": [dataclasses.asdict(r) for r in results]}, indent=1)
                    + "\n")
    print(f"companion: wrote {path}")
    check_fleet(results)
    return 0


def _demo(args: argparse.Namespace) -> int:
    from companion.flight.demo import demo

    given: dict[str, Any] = {k: v for k, v in (("instance", args.instance),
                                                ("scenario", args.scenario),
                                                ("mission_name", args.mission)) if v is not None}
    if args.methods is not None:
        given["methods"] = [m.strip() for m in args.methods.split(",") if m.strip()]
    demo(args.out, speed=args.speed, **given)
    return 0


def _flight_report(args: argparse.Namespace) -> int:
    from companion.flight.report import LEGEND, summary, write_report

    out = write_report(args.log, args.out or args.log.with_suffix(".png"))
    for k, v in summary(args.log).items():
        print(f"{k:>14}: {v:.3f}")
    for line in LEGEND:
        print(f"  {line}")
    print(f"companion: wrote {out}")
    return 0


def _px4_compare(args: argparse.Namespace) -> int:
    import shlex

    from companion.evaluation.px4compare import AUTOPILOTS, CONDITIONS, CORRIDOR_M, METHODS, compare, table
    from companion.flight.px4sih import find_px4_sih

    autopilots = args.autopilots.split(",")
    conditions = list(CONDITIONS) if args.conditions == "all" else args.conditions.split("|")
    methods = args.methods.split(",")
    for given, known, what in ((autopilots, AUTOPILOTS, "autopilot"),
                               (conditions, list(CONDITIONS), "condition"),
                               (methods, METHODS, "method")):
        unknown = [g for g in given if g not in known]
        if unknown:
            raise ValueError(f"unknown {what} {unknown[0]!r}: one of {', '.join(known)}")
    if args.runs < 1:
        raise ValueError(f"--runs must be at least 1, got {args.runs}")
    if args.model is not None and "paper" in methods:
        raise ValueError("--model is the model `best` flies: leave paper out of --methods "
                         "(it flies its own feature set)")
    flights = compare(autopilots, conditions, methods, args.runs, _mission_file(Path(args.mission)),
                      args.instance, args.px4_sih or find_px4_sih(), shlex.split(args.sitl_args),
                      fly_args=() if args.model is None else ("--model", str(args.model)),
                      keep=args.keep)
    text = (f"Mission {args.mission}, {args.runs} flight(s) per cell (medians); deviations in "
            "cm from the mission's path, on the ground truth and on the estimate the companion "
            f"flew on; each flight on a fresh boot, with a {CORRIDOR_M:g} m corridor.\n\n"
            + table(flights, autopilots) + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    print(f"companion: wrote {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    check_required(parser, args)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    handlers = {"dataset": _dataset, "train": _train, "predict-report": _report, "models": _models,
                "eval": _eval, "sweep": _sweep, "tune": _tune, "mission": _mission, "fly": _fly,
                "fleet": _fleet, "command": _command, "demo": _demo, "report": _flight_report,
                "px4-compare": _px4_compare}
    try:
        return handlers[args.command](args)
    except ModuleNotFoundError as exc:
        if exc.name in ("torch", "tqdm"):
            print(f"companion: {args.command} needs the training extra: pip install -e '.[train]'",
                  file=sys.stderr)
            return 2
        raise
    except (FileError, ValueError, FileNotFoundError, RuntimeError) as exc:  # incl. FlightError
        print(f"companion: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader left (`companion models list | head`)
        return reader_left()


if __name__ == "__main__":
    raise SystemExit(main())
