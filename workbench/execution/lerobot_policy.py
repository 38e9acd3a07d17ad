"""LeRobot's policies (ACT, Diffusion Policy, ...) as a workbench policy: a `lerobot-train` checkpoint run in the
cell through the same loop, executor, safety and logs as every other policy (`workbench run|compare --policy
lerobot --pretrained DIR`).

LeRobot runs in this process, so this module needs the LeRobot environment (lerobot 0.4.4 pins torch < 2.11, this
project's own environment has a newer torch): `SETUP` is the one command that makes it. Inference is LeRobot's own
path, `lerobot.utils.control_utils.predict_action` (what `lerobot-record` calls on a real robot): the checkpoint's
pre-processor (batching, its normaliser with the training set's statistics), `select_action` (ACT's and Diffusion
Policy's action queues included), the post-processor (un-normalising the action).

The observation is built from what the cell senses, named as `workbench export lerobot` names it
(`workbench.interop.lerobot_format`): the slave's joints `observation.state`, the Kinect crop
`observation.images.kinect` (enlarged by the export's nearest-neighbour video scale, read off the checkpoint's image
shape), the wrist wrench `observation.force` and the depth `observation.depth`; only the features the model reads
(ACT and Diffusion Policy: the state and the cameras; LeRobot's normaliser lists the export's other vectors too).
The master's joints exist only while a person teaches: a policy that reads them is refused.
The action is the slave's next joint target, as the export's `action` is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.data import lerobot_names as fmt
from workbench.errors import UserError
from workbench.execution.learned import DEFAULT_HORIZON_S
from workbench.execution.policy import Action, Observation, Policy

SETUP = ("python3.11 -m venv ~/lerobot-env && ~/lerobot-env/bin/pip install -e '.[lerobot]' "
         "(docs/interop.md, \"LeRobot's policies in the cell\")")
CROP = 130  # the Kinect crop's side, pixels (workbench.perception)
# The export's features the cell senses while a policy runs, and where they come from in an Observation.
# (The loop's contact force is the reflected wrench's force only, so `observation.reflected_force` is not among them.)
SENSED = {fmt.STATE: "joint_pos", fmt.RGB_KEY: "rgb", fmt.FORCE: "ft", fmt.DEPTH_KEY: "depth"}


def require_lerobot():
    """The lerobot package, or a UserError naming the set-up command."""
    try:
        import lerobot
    except ImportError:
        raise UserError(f"--policy lerobot needs LeRobot, which this Python ({_python()}) does not have: set up its "
                        f"environment with `{SETUP}` and run workbench from there") from None
    return lerobot


def _python() -> str:
    import sys

    return sys.executable


def find_pretrained(path: str | Path) -> Path:
    """The folder holding a LeRobot policy's `config.json` and `model.safetensors`, given it, a `lerobot-train`
    checkpoint (`.../checkpoints/005000`: its `pretrained_model/`) or a training's output folder (its
    `checkpoints/last/pretrained_model/`). UserError naming what is missing otherwise."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"--pretrained {path} is not a folder: give a lerobot-train output folder or its "
                        f"checkpoints/<step>/pretrained_model")
    for candidate in (path, path / "pretrained_model", path / "checkpoints" / "last" / "pretrained_model"):
        if (candidate / "config.json").is_file() and (candidate / "model.safetensors").is_file():
            return candidate
    raise UserError(f"--pretrained {path} holds no LeRobot policy (config.json and model.safetensors, here or in "
                    f"pretrained_model/ or checkpoints/last/pretrained_model/): train one with `lerobot-train` on "
                    f"`workbench export lerobot` output")


def load_lerobot_config(folder: Path):
    """The checkpoint's PreTrainedConfig, checked against what the cell gives (`check_features`)."""
    require_lerobot()
    from lerobot.configs.policies import PreTrainedConfig

    try:
        config = PreTrainedConfig.from_pretrained(folder)
    except Exception as err:  # draccus' parse errors name the field; one line is enough
        raise UserError(f"--pretrained {folder}/config.json is not a LeRobot policy configuration "
                        f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None
    check_features(config, folder)
    return config


def check_features(config, folder: Path) -> None:
    """Refuse a policy whose inputs the cell cannot give, or whose action is not the slave's 6 joint targets."""
    read = _read_features(config)
    unknown = [key for key in read if key not in SENSED]
    if unknown:
        why = (" (the master's joints exist only while a person teaches)" if fmt.MASTER_STATE in unknown else "")
        raise UserError(f"the policy in {folder} reads {', '.join(unknown)}, which the cell does not give a running "
                        f"policy{why}: train it on `workbench export lerobot` output, whose features it reads are "
                        f"{', '.join(SENSED)}")
    for key, feature in read.items():
        shape = tuple(feature.shape)
        if key == fmt.RGB_KEY:
            if len(shape) != 3 or shape[0] != 3 or shape[1] != shape[2] or shape[1] % CROP:
                raise UserError(f"the policy in {folder} reads {key} of shape {list(shape)}, not the Kinect crop "
                                f"(3, {CROP}k, {CROP}k): train it on `workbench export lerobot` output")
        elif key == fmt.DEPTH_KEY:
            if shape[:2] != (CROP, CROP):
                raise UserError(f"the policy in {folder} reads {key} of shape {list(shape)}, not the "
                                f"({CROP}, {CROP}, 1) depth crop: train it on `workbench export lerobot` output")
        elif shape != (6,):
            raise UserError(f"the policy in {folder} reads {key} of shape {list(shape)}, not (6,): it was trained "
                            f"on another robot's data")
    action = config.action_feature
    if action is None or tuple(action.shape) != (6,):
        raise UserError(f"the policy in {folder} outputs {None if action is None else list(action.shape)} as its "
                        f"action, not the slave's 6 joint targets: train it on `workbench export lerobot` output")


def _read_features(config) -> dict:
    """The input features the policy's model reads: the state, the environment state and the cameras (LeRobot's
    ACT and Diffusion Policy read these; other STATE features are only normalised)."""
    read = dict(config.image_features)
    for feature in (config.robot_state_feature, config.env_state_feature):
        if feature is not None:
            key = next(k for k, v in config.input_features.items() if v is feature)
            read[key] = feature
    return read


def pretrained_type(path: str | Path) -> str:
    """The policy type ("act", "diffusion", ...) a LeRobot policy folder's config.json names, read without LeRobot
    (compare names its policies by it, in a process that may not import LeRobot)."""
    import json

    folder = find_pretrained(path)
    try:
        return str(json.loads((folder / "config.json").read_text())["type"])
    except (ValueError, KeyError, TypeError):
        raise UserError(f"--pretrained {folder}/config.json names no policy type: it is not a LeRobot policy's "
                        f"configuration") from None


def pretrained_fingerprint(path: str | Path) -> str:
    """The SHA-256 of a LeRobot policy folder's config, weights and processors (compare's case stamps), read without
    LeRobot."""
    import hashlib

    digest = hashlib.sha256()
    for file in sorted(find_pretrained(path).iterdir()):
        if file.is_file() and (file.suffix == ".safetensors" or file.name.startswith("policy_")
                               or file.name == "config.json"):
            digest.update(file.name.encode())
            digest.update(file.read_bytes())
    return digest.hexdigest()


class LeRobotPolicy(Policy):
    """A LeRobot policy's `select_action`, once per prediction tick.

    Args:
        pretrained: `find_pretrained`'s argument.
        task: the language instruction (LeRobot's `task`; `workbench.data.lerobot_names.task_of` gives the
            export's for a bowl and volume; ACT and Diffusion Policy do not read it).
        horizon_s: the policy has no notion of "done" (LeRobot's sim envs end on success or time): the episode
            ends after this many seconds, as the learned policy's.
    """

    name = "lerobot"

    def __init__(self, pretrained: str | Path, task: str = "", horizon_s: float = DEFAULT_HORIZON_S):
        super().__init__()
        self.folder = find_pretrained(pretrained)  # a wrong folder is named before a missing LeRobot
        self.config = load_lerobot_config(self.folder)
        import torch
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        self.config.device = "cpu" if not torch.cuda.is_available() else self.config.device
        self.config.pretrained_path = str(self.folder)
        self.device = torch.device(self.config.device)
        self.model = get_policy_class(self.config.type).from_pretrained(self.folder, config=self.config)
        self.model.eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            self.config, pretrained_path=str(self.folder),
            preprocessor_overrides={"device_processor": {"device": str(self.device)}})
        self.read = _read_features(self.config)
        rgb = self.read.get(fmt.RGB_KEY)
        self.video_scale = 1 if rgb is None else int(rgb.shape[1]) // CROP
        self.task = task
        self.horizon_s = horizon_s
        self.kind = self.config.type  # "act", "diffusion", ...

    def reset(self) -> None:
        self.model.reset()  # empties the action queues
        self.switches = []

    def wants_images(self) -> bool:
        return fmt.RGB_KEY in self.read or fmt.DEPTH_KEY in self.read

    def observation(self, observation: Observation) -> dict[str, np.ndarray]:
        """The frame LeRobot's `predict_action` takes: numpy arrays keyed as the export's features."""
        frame = {}
        for key in self.read:
            value = getattr(observation, SENSED[key])
            if key == fmt.RGB_KEY and self.video_scale > 1:
                value = value.repeat(self.video_scale, axis=0).repeat(self.video_scale, axis=1)
            elif key == fmt.DEPTH_KEY:
                value = np.asarray(value, np.float32)[..., None]
            else:
                value = np.asarray(value, np.float32)
            frame[key] = np.ascontiguousarray(value)
        return frame

    def act(self, observation: Observation) -> Action:
        from lerobot.utils.control_utils import predict_action

        action = predict_action(self.observation(observation), self.model, self.device, self.preprocessor,
                                self.postprocessor, use_amp=False, task=self.task, robot_type=fmt.ROBOT_TYPE)
        target = action.detach().cpu().numpy().reshape(-1).astype(float)
        # "learned": a learned policy's ticks, as the LSTM's (the learned share of reports)
        return Action(target, "learned", done=observation.t >= self.horizon_s, info={"lerobot": self.kind})

    def diagnostics(self) -> dict:
        return {"lerobot": {"type": self.kind, "pretrained": str(self.folder)}}
