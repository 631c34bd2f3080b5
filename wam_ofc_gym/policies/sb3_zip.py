"""Loading a stable-baselines3 ``.zip`` without running code from it (the default of
:meth:`~wam_ofc_gym.policies.sb3.SB3Policy.load`).

An SB3 zip holds the network weights (``*.pth``, which SB3 reads with ``torch.load(weights_only=True)``: no
code) and a JSON ``data`` file in which every entry that is not plain JSON (the policy class, the spaces,
the schedules, buffers) is a base64 *cloudpickle*: unpickling it can run any code the file's author chose.
:func:`safe_load` unpickles nothing: it reads the plain entries, and passes SB3 a replacement for every
pickled one through ``custom_objects`` (SB3 then does not deserialize that entry):

* ``policy_class``: the algorithm's own ``MlpPolicy`` class, after checking that the human-readable dump
  beside the pickle names that class (any other, custom, policy class needs ``trusted=True``);
* ``observation_space`` / ``action_space``: ``Box`` spaces rebuilt from the dump's dtype, shape and bounds;
* schedules (``lr_schedule``, ``clip_range``, ...) constants, ``train_freq`` 1 step, everything else
  (buffers of the last rollout, episode statistics, replay-buffer classes) ``None``;
* ``buffer_size`` / ``n_steps`` 1, so that a file cannot make the loader allocate a huge buffer.

* ``policy_kwargs`` that hold a class (SB3 pickles the whole dict then): rebuilt from the readable dump
  beside the pickle when every entry is plain JSON except an ``activation_fn`` named in
  :data:`SAFE_ACTIVATIONS` (torch's own ``ReLU``, ``Tanh``, ...), which is then taken from ``torch.nn``, and a
  ``features_extractor_class`` named in :data:`SAFE_EXTRACTORS` (this package's
  :class:`~wam_ofc_gym.policies.features.TimeToGoFeatures` and
  :class:`~wam_ofc_gym.policies.features.EnsembleFeatures`), imported from this package.

Of the replaced entries only the policy class, the spaces and ``policy_kwargs`` are used to act
(``predict``). A zip whose ``policy_kwargs`` hold any other object (a custom class, another features
extractor) cannot be loaded this way: it needs ``trusted=True``. Every problem is a ``ValueError``.
"""

from __future__ import annotations

import json
import re
import zipfile

import numpy as np

#: Largest ``data`` entry read, bytes.
MAX_DATA_BYTES = 16 << 20

_SERIALIZED = ":serialized:"

#: Activation classes a pickled ``policy_kwargs`` may name and :func:`safe_load` rebuilds (from ``torch.nn``).
SAFE_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Softplus")

#: Features extractors a pickled ``policy_kwargs`` may name and :func:`safe_load` rebuilds: this package's own
#: (class path -> module, class name), with plain-JSON ``features_extractor_kwargs``.
SAFE_EXTRACTORS = {f"wam_ofc_gym.policies.features.{name}": ("wam_ofc_gym.policies.features", name)
                   for name in ("TimeToGoFeatures", "EnsembleFeatures")}


def is_serialized(item) -> bool:
    """True for an entry SB3 stored as a cloudpickle."""
    return isinstance(item, dict) and _SERIALIZED in item


def read_data(path) -> dict:
    """The JSON ``data`` dict of the SB3 zip at ``path``, unpickling nothing."""
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo("data")
            if info.file_size > MAX_DATA_BYTES:
                raise ValueError(f"{str(path)!r}: its 'data' entry declares {info.file_size} bytes; at most {MAX_DATA_BYTES}")
            data = json.loads(z.read(info).decode("utf-8"))
    except KeyError:
        raise ValueError(f"{str(path)!r} is not a stable-baselines3 model (no 'data' entry)") from None
    except (OSError, zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{str(path)!r} is not a stable-baselines3 model ({type(e).__name__}: {e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{str(path)!r} is not a stable-baselines3 model ('data' is not a mapping)")
    return data


def detect_algo(data: dict) -> str | None:
    """The SB3 algorithm (``"sac"``, ``"td3"``, ``"ddpg"``, ``"ppo"``, ``"a2c"``) the ``data`` of a zip belongs
    to, from its hyperparameter names; ``None`` if it is none of them."""
    keys = set(data)
    if "target_entropy" in keys:
        return "sac"
    if "policy_delay" in keys:
        return "ddpg" if data.get("policy_delay") == 1 and data.get("target_policy_noise") == 0 else "td3"
    if "clip_range" in keys and "n_epochs" in keys:
        return "ppo"
    if "gae_lambda" in keys:
        return "a2c"
    return None


def _dumped_class(item) -> tuple[str | None, str | None]:
    """(module, class name) of a pickled class from SB3's readable dump beside the pickle."""
    module = item.get("__module__") if isinstance(item.get("__module__"), str) else None
    m = re.match(r"<function ([\w.]+)\.__init__ at", str(item.get("__init__", "")))
    return module, (m.group(1) if m else None)


def _policy_kwargs(item: dict, path) -> dict:
    """``policy_kwargs`` rebuilt from SB3's readable dump beside its pickle: plain JSON entries as they are, an
    ``activation_fn`` named in :data:`SAFE_ACTIVATIONS` from ``torch.nn``; ``ValueError`` for anything else."""
    import torch

    if item.get(":type:") != "<class 'dict'>":
        raise ValueError(f"{str(path)!r} stores policy_kwargs of {item.get(':type:')!r}, not a dict: use trusted=True "
                         "(--trust-agent) only for a file you trust")
    import importlib

    out = {}
    for name, value in item.items():
        if name in (":type:", _SERIALIZED):
            continue
        m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", value) if isinstance(value, str) else None
        e = re.fullmatch(r"<class '([\w.]+)'>", value) if isinstance(value, str) else None
        if name == "activation_fn" and m and m.group(1) in SAFE_ACTIVATIONS:
            out[name] = getattr(torch.nn, m.group(1))
        elif name == "features_extractor_class" and e and e.group(1) in SAFE_EXTRACTORS:
            module, cls = SAFE_EXTRACTORS[e.group(1)]
            out[name] = getattr(importlib.import_module(module), cls)
        elif isinstance(value, str):  # the dump of an object that is not plain JSON (no policy keyword is a string)
            raise ValueError(f"{str(path)!r} stores policy_kwargs[{name!r}] = {value!r}, which this loader does not "
                             f"rebuild (activation_fn may be torch.nn's {', '.join(SAFE_ACTIVATIONS)}, features_extractor_class "
                             f"{', '.join(SAFE_EXTRACTORS)}): use trusted=True "
                             "(--trust-agent) only for a file you trust")
        else:
            out[name] = value
    return out


def _parse_bounds(text, shape: tuple) -> np.ndarray:
    tokens = str(text).strip().strip("[]").split()
    arr = np.array([float(t) for t in tokens], dtype=float)
    return np.broadcast_to(arr, shape) if arr.size == 1 else arr.reshape(shape)


def _box(item, name: str, path):
    from gymnasium import spaces

    try:
        if "Box" not in str(item.get(":type:")):
            raise ValueError(f"a {item.get(':type:')}")
        shape = tuple(int(n) for n in item["_shape"])
        dtype = np.dtype(str(item["dtype"]))
        if dtype.kind != "f":
            raise ValueError(f"dtype {dtype}")
        low, high = _parse_bounds(item["low"], shape), _parse_bounds(item["high"], shape)
        return spaces.Box(low=low.astype(dtype), high=high.astype(dtype), shape=shape, dtype=dtype)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{str(path)!r}: cannot rebuild its {name} without unpickling ({e}); it is not a Box of "
                         f"floats: load it with trusted=True (only for a file you trust)") from None


def custom_objects(data: dict, algo_cls, path) -> dict:
    """Replacements for every pickled entry of ``data`` (see the module docstring)."""
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import FloatSchedule

    policy_cls = algo_cls.policy_aliases["MlpPolicy"]
    out: dict = {}
    for key, item in data.items():
        if not is_serialized(item):
            continue
        if key == "policy_class":
            module, name = _dumped_class(item)
            if (module, name) != (policy_cls.__module__, policy_cls.__qualname__):
                raise ValueError(f"{str(path)!r} uses the policy class {module}.{name}, not "
                                 f"{policy_cls.__module__}.{policy_cls.__qualname__} (MlpPolicy): loading it runs "
                                 "code from the file; use trusted=True (--trust-agent) only for a file you trust")
            out[key] = policy_cls
        elif key in ("observation_space", "action_space"):
            out[key] = _box(item, key, path)
        elif key == "policy_kwargs":
            out[key] = _policy_kwargs(item, path)
        elif key in ("lr_schedule", "clip_range"):
            out[key] = FloatSchedule(0.0) if key == "lr_schedule" else 0.2
        elif key == "learning_rate":
            out[key] = 0.0
        elif key == "train_freq":
            out[key] = TrainFreq(1, TrainFrequencyUnit.STEP)
        else:
            out[key] = None
    for key in ("buffer_size", "n_steps"):
        if key in data:
            out[key] = 1
    return out


def safe_load(path, algo_cls):
    """``algo_cls.load(path)`` without unpickling anything from the file (module docstring); ``ValueError``
    for a file it cannot load that way, or one whose weights do not fit the rebuilt network."""
    data = read_data(path)
    objects = custom_objects(data, algo_cls, path)
    try:
        return algo_cls.load(str(path), device="cpu", custom_objects=objects)
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError, AssertionError, zipfile.BadZipFile) as e:
        raise ValueError(f"{str(path)!r} cannot be loaded as a {algo_cls.__name__} agent "
                         f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None
