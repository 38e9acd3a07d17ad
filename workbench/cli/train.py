"""`workbench train dcae|lstm`: train the paper's DCAE and LSTM-RNN on recorded episodes.

    workbench train dcae --data A.h5 B.h5 --modality rgb --out runs/DCAE.pt [--positions s1,s4]
    workbench train lstm --data A.h5 --dcae runs/DCAE.pt --out runs/LSTM.pt --positions s1,s4
    workbench train dcae --data A.h5 P.h5 --experiment A1-A7r_s1s4 --out runs/DCAE.pt
    workbench train lstm --data A.h5 --experiment A1-A7r_s1s4 --dcae runs/DCAE.pt --out runs/LSTM.pt

Each writes the checkpoint plus loss-curve (and, for the DCAE, reconstruction) PNGs next to --out.
torch is imported inside the command functions only, so `workbench --help` stays instant.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.configs import (
    RECOMMENDED_POSITION_WEIGHT,
    CalibrationConfig,
    DCAETrainConfig,
    LSTMConfig,
    LSTMTrainConfig,
)
from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.paths import input_file, number, output_file, torch_device
from workbench.errors import UserError


def _csv(text: str) -> tuple[str, ...]:
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    if not items:
        raise argparse.ArgumentTypeError("give a comma-separated list, e.g. s1,s4")
    return items


def _common(p: argparse.ArgumentParser) -> None:
    sel = p.add_argument_group("data selection (episode attributes; several values comma-separated)")
    sel.add_argument("--data", nargs="+", required=True, metavar="FILE.h5", help="episode files (HDF5 layout)")
    sel.add_argument("--experiment", metavar="NAME",
                     help="a paper experiment name, e.g. A1-A7r_s1s4 (instead of --positions)")
    sel.add_argument("--positions", type=_csv, metavar="s1,s4", help="bowl positions to keep")
    sel.add_argument("--sources", type=_csv, metavar="teleop,scripted,planner", help="episode sources to keep")
    sel.add_argument("--bowls", type=_csv, metavar="yellow,green", help="bowls to keep")
    sel.add_argument("--volumes", type=_csv, metavar="high,low", help="barley volumes to keep")
    sel.add_argument("--holdout", type=float, default=CalibrationConfig.holdout,
                     help="fraction of episodes held out for validation and calibration (default %(default)g)")
    run = p.add_argument_group("run")
    run.add_argument("--out", required=True, metavar="MODEL.pt", help="checkpoint to write (figures go next to it)")
    run.add_argument("--batch-size", type=int, default=DCAETrainConfig.batch_size,
                     help="default %(default)s (the paper's)")
    run.add_argument("--lr", type=float, default=DCAETrainConfig.lr, help="Adam learning rate (default %(default)g)")
    run.add_argument("--device", default=DCAETrainConfig.device, help="auto (cuda when available), cpu, cuda or cuda:N")
    run.add_argument("--seed", type=arg_types.seed, default=DCAETrainConfig.seed,
                     help="seed for initialisation, batches and the split")
    run.add_argument("--threads", type=int, default=None,
                     help="torch CPU threads (default: the free cores: those this process may use less the "
                          "1-minute load average, at least 1; torch's own default slows down when a core is busy)")
    run.add_argument("--quantile", type=float, default=CalibrationConfig.quantile,
                     help="confidence threshold quantile (default %(default)g)")
    run.add_argument("--quiet", action="store_true", help="no progress bars")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train the DCAE or the LSTM-RNN on recorded episodes",
        description="Train the paper's DCAE (images -> 10 features) or LSTM-RNN (features + joints at t -> t+1). "
                    "Writes a self-describing checkpoint with calibrated confidence thresholds, and figures.",
        **examples("workbench train dcae --data runs/dev/exp1.h5 --out runs/dev/dcae.pt --epochs 6",
                   "workbench train lstm --data runs/dev/exp1.h5 --dcae runs/dev/dcae.pt --out runs/dev/lstm.pt"))
    models = parser.add_subparsers(dest="model", metavar="MODEL", required=True)

    dcae = models.add_parser("dcae", help="train the DCAE on image crops",
                             description="Train the DCAE on the crops of the selected episodes "
                                         "(default: every episode; with --experiment: the DCAE part).",
                             **examples("workbench train dcae --data runs/dev/exp1.h5 --out runs/dev/dcae.pt "
                                        "--epochs 6",
                                        "workbench train dcae --data exp2.h5 planned.h5 --experiment A1-A7r_s1s4 "
                                        "--out runs/A1-A7r.pt"))
    _common(dcae)
    dcae.add_argument("--modality", choices=("rgb", "depth"), default="rgb", help="which crops (default rgb)")
    dcae.add_argument("--epochs", type=int, default=DCAETrainConfig.epochs, help="default %(default)s (the paper's)")
    dcae.add_argument("--precision", choices=("auto", "fp32", "bf16"), default=DCAETrainConfig.precision,
                      help="auto: bf16 autocast on CUDA and on CPUs with native bf16, else fp32")
    dcae.add_argument("--position-weight", type=float, default=RECOMMENDED_POSITION_WEIGHT, metavar="W",
                      help="weight of the auxiliary bowl-position objective beside the reconstruction (default "
                           "%(default)g; 0 = the paper's reconstruction only; docs/learners.md)")
    dcae.add_argument("--volume-weight", type=float, default=DCAETrainConfig.volume_weight, metavar="W",
                      help="weight of the auxiliary barley-level objective (high/low) beside the reconstruction "
                           "(default %(default)g: off; docs/learners.md)")
    dcae.add_argument("--spoon-weight", type=float, default=DCAETrainConfig.spoon_weight, metavar="W",
                      help="count the spoon's pixels (from the recorded joints' forward kinematics) 1 + W times in "
                           "the reconstruction loss (default %(default)g: off; docs/learners.md, 'Drawing the spoon')")
    dcae.set_defaults(func=run_dcae)

    lstm = models.add_parser("lstm", help="train the LSTM-RNN on DCAE features + joint angles",
                             description="Train the LSTM-RNN on the selected demonstrations (default sources: "
                                         "teleop, scripted; with --experiment: the LSTM part).",
                             **examples("workbench train lstm --data runs/dev/exp1.h5 --dcae runs/dev/dcae.pt "
                                        "--out runs/dev/lstm.pt --iterations 600"))
    _common(lstm)
    lstm.add_argument("--dcae", required=True, metavar="DCAE.pt", help="the trained DCAE checkpoint")
    lstm.add_argument("--iterations", type=int, default=LSTMTrainConfig.iterations,
                      help="default %(default)s (the paper's)")
    lstm.add_argument("--window", type=int, default=LSTMConfig.window,
                      help="input queue length in steps (default %(default)s)")
    lstm.add_argument("--hidden-size", type=int, default=LSTMConfig.hidden_size,
                      help="LSTM units per layer (default %(default)s)")
    lstm.add_argument("--layers", type=int, default=LSTMConfig.num_layers,
                      help="stacked LSTM layers (default %(default)s)")
    lstm.add_argument("--noise", type=float, default=LSTMConfig.input_noise_std,
                      help="input noise std, normalised units (default %(default)g)")
    lstm.add_argument("--force", action="store_true",
                      help="force-aware: the slave's filtered contact force (obs/reflected_force, N) in the input and "
                           "predicted with the next joints; the bilateral executor pushes against the predicted "
                           "force (default off: the paper's LSTM, features + joints)")
    lstm.add_argument("--force-output-only", action="store_true",
                      help="with --force: the force predicted but kept out of the input (no loop through the sensed "
                           "force; the executor pushes against the prediction)")
    lstm.add_argument("--joint-target", choices=("absolute", "increment"), default=LSTMConfig.joint_target,
                      help="what the LSTM predicts for the joints: the next angles (default, the paper's) or their "
                           "change, scaled per joint (standing still then costs as much as any other error)")
    lstm.add_argument("--phase", action="store_true",
                      help="give the LSTM a clock: the steps since the scoop began as a last input (default off)")
    lstm.add_argument("--chunk", type=int, default=LSTMConfig.chunk, metavar="K",
                      help="steps predicted at once (action chunks, as ACT): the head predicts the next K inputs and "
                           "the online predictor acts on the temporal ensemble of every chunk's prediction for the "
                           "next step (default %(default)s: the paper's next step)")
    lstm.add_argument("--scheduled-sampling", type=float, default=LSTMTrainConfig.scheduled_sampling, metavar="P",
                      help="train on the model's own predictions: each input's features and joints replaced by its "
                           "prediction of them with a probability ramped from 0 to P over the first half of training "
                           "(parallel scheduled sampling; default %(default)g: off)")
    lstm.add_argument("--closed-loop", type=int, default=0, metavar="N",
                      help="then run the learned policy N times at each position it was taught at (bowl and volume "
                           "alternating) and report its closed-loop success beside the one-step error; cases in "
                           "OUT_closed_loop/ (default 0: off)")
    lstm.add_argument("--ensemble", type=int, default=LSTMTrainConfig.ensemble, metavar="K",
                      help="LSTMs for the ensemble confidence signal, the main one included; the K-1 others train "
                           "on bootstrap resamples, each as long as the main one (default %(default)s; 1: off)")
    lstm.add_argument("--workers", type=int, default=None, metavar="N",
                      help="processes that train the K LSTMs side by side on the CPU, one torch thread each "
                           "(default: as many as --threads; 1: one after another)")
    lstm.set_defaults(func=run_lstm)


def _check_before_training(args: argparse.Namespace) -> None:
    """Everything that would otherwise fail after the training: numbers, inputs, the device, the output."""
    number(args.lr, "--lr", above=0)
    number(args.holdout, "--holdout", at_least=0, at_most=1)
    number(args.quantile, "--quantile", at_least=0, at_most=1)
    if getattr(args, "noise", None) is not None:
        number(args.noise, "--noise", at_least=0)
    if getattr(args, "scheduled_sampling", None) is not None:
        number(args.scheduled_sampling, "--scheduled-sampling", at_least=0, at_most=1)
    if getattr(args, "chunk", 1) < 1:
        raise UserError(f"--chunk {args.chunk}: give the steps predicted at once, at least 1 (1: the paper's next "
                        f"step; ACT uses tens at 50 Hz, e.g. --chunk 5 is half a second at 10 Hz)")
    if getattr(args, "force_output_only", False) and not args.force:
        raise UserError("--force-output-only needs --force: it keeps the predicted force out of the input")
    if getattr(args, "position_weight", None) is not None:
        number(args.position_weight, "--position-weight", at_least=0)
        number(args.volume_weight, "--volume-weight", at_least=0)
        number(args.spoon_weight, "--spoon-weight", at_least=0)
    if getattr(args, "ensemble", None) is not None:
        number(args.ensemble, "--ensemble", at_least=1)
    if getattr(args, "closed_loop", None) is not None:
        number(args.closed_loop, "--closed-loop", at_least=0)
    if getattr(args, "workers", None) is not None:
        number(args.workers, "--workers", at_least=1)
    for path in args.data:
        input_file(path, "--data", "record episodes with `workbench collect` or `workbench teleop`")
    if getattr(args, "dcae", None) is not None:
        input_file(args.dcae, "--dcae", "train it with `workbench train dcae`")
    torch_device(args.device)
    if args.threads is not None:
        number(args.threads, "--threads", at_least=1)
    output_file(args.out, "--out", "MODEL.pt")


def _threads(args: argparse.Namespace) -> int:
    """The CPU threads to train with (--threads, else the free cores), said in the first line of output."""
    from workbench.cores import free_cores, thread_line

    measured = None if args.threads else free_cores()
    threads = args.threads or measured[1]
    device = args.device
    if device == "auto":
        import torch

        device = "cuda" if torch.cuda.is_available() else "cpu"
    print(thread_line(device, threads, measured), flush=True)
    return threads


def _filters(args: argparse.Namespace, part: str):
    from learners.data import EpisodeFilter
    from learners.experiments import DEMONSTRATION_SOURCES, parse_experiment

    if args.experiment:
        if args.positions:
            raise UserError("--experiment already chooses the positions; drop --positions or --experiment")
        spec = parse_experiment(args.experiment)
        sources = args.sources or DEMONSTRATION_SOURCES
        filters = spec.dcae_filters(sources) if part == "dcae" else spec.lstm_filters(sources)
        return filters, f"experiment {spec.name} ({part} part)"
    sources = args.sources or (DEMONSTRATION_SOURCES if part == "lstm" else None)
    f = EpisodeFilter(positions=args.positions, sources=sources, bowls=args.bowls, volumes=args.volumes)
    return (f,), f.describe()


def _report(kind: str, result) -> None:
    s = result.summary
    held = s["final_held_out_loss"]
    thresholds = ", ".join(f"{k} {v:.4g}" for k, v in s["thresholds"].items())
    print(f"wrote {result.checkpoint} ({kind}, {s['device']}, {s['wall_s']:.1f} s; final loss "
          f"{s['final_train_loss']:.4g}, held-out {'-' if held is None else format(held, '.4g')}; "
          f"thresholds {thresholds} from {s['calibrated_on']} data)")
    for fig in result.figures:
        print(f"wrote {fig}")


def run_dcae(args: argparse.Namespace) -> int:
    _check_before_training(args)  # before torch is imported: a refusal is instant
    started, code = _session_start()
    from learners.jobs import train_dcae_job
    from learners.train import DCAETrainConfig
    from workbench.perception.spoon import episode_spoon_masks

    filters, selection = _filters(args, "dcae")
    result = train_dcae_job(
        args.data, filters, args.modality, args.out,
        train_config=DCAETrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed,
                                     device=args.device, precision=args.precision, threads=_threads(args),
                                     progress=not args.quiet, position_weight=args.position_weight,
                                     volume_weight=args.volume_weight, spoon_weight=args.spoon_weight),
        calibration=_calibration(args),
        selection=selection, spoon_masks=episode_spoon_masks)
    print(f"DCAE: {result.summary['train_images']} training and {result.summary['held_out_images']} held-out crops, "
          f"{result.summary['images_per_s']:.0f} images/s ({result.summary['precision']})")
    _report("DCAE", result)
    _record_session(args, started, code)
    return 0


def _record_session(args: argparse.Namespace, started: float, code: dict) -> None:
    """The command, its commit and time beside the checkpoint (`MODEL.provenance.json`; a retraining adds one)."""
    import time

    from workbench.provenance import append_session, sidecar

    append_session(Path(args.out).parent, time.perf_counter() - started, code, file=sidecar(args.out))


def _calibration(args: argparse.Namespace) -> CalibrationConfig:
    low = min(CalibrationConfig.low_quantile, args.quantile)  # the low threshold may not exceed the high one
    return CalibrationConfig(holdout=args.holdout, quantile=args.quantile, low_quantile=low)


def _session_start() -> tuple[float, dict]:
    import time

    from workbench.provenance import git_state

    return time.perf_counter(), git_state()


def run_lstm(args: argparse.Namespace) -> int:
    _check_before_training(args)  # before torch is imported: a refusal is instant
    started, code = _session_start()
    from learners.jobs import train_lstm_job
    from learners.lstm import LSTMConfig
    from learners.train import LSTMTrainConfig

    filters, selection = _filters(args, "lstm")
    from learners.checkpoint import load_dcae

    dcae = load_dcae(args.dcae)
    threads = _threads(args)
    result = train_lstm_job(
        args.data, filters, args.dcae, args.out,
        model_config=LSTMConfig(feature_dim=dcae.config.feature_dim, hidden_size=args.hidden_size,
                                num_layers=args.layers, window=args.window, input_noise_std=args.noise,
                                force_dim=3 if args.force else 0, force_input=not args.force_output_only,
                                joint_target=args.joint_target, phase_input=args.phase, chunk=args.chunk),
        train_config=LSTMTrainConfig(iterations=args.iterations, batch_size=args.batch_size, lr=args.lr,
                                     seed=args.seed, device=args.device, threads=threads,
                                     progress=not args.quiet, ensemble=args.ensemble,
                                     workers=args.workers or threads,
                                     scheduled_sampling=args.scheduled_sampling),
        calibration=_calibration(args),
        selection=selection)
    members = result.summary["ensemble_members"]
    ensemble = f"; ensemble of {members} LSTMs ({result.summary['ensemble_wall_s']:.1f} s for all of them)" \
        if members else ""
    print(f"LSTM: {result.summary['train_episodes']} training and {result.summary['held_out_episodes']} held-out "
          f"episodes; one-step joint error {result.summary['one_step_joint_mae_rad']:.4f} rad{ensemble}")
    _report("LSTM", result)
    _record_session(args, started, code)
    if args.closed_loop:
        from tqdm import tqdm

        from workbench.eval.closed_loop import closed_loop_folder, closed_loop_success, format_summary

        print(format_summary(closed_loop_success(args.out, args.closed_loop, workers=max(1, threads),
                                                 progress=None if args.quiet else tqdm)))
        print(f"wrote {closed_loop_folder(args.out) / 'closed_loop.json'}")
    return 0
