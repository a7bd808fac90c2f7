"""Hyperparameter files (``hyperparams/<algo>.yml``) and the safe reading of their values.

The zoo ``eval``s strings such as ``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``; here they are read
with :mod:`ast` and only literals, ``dict(...)`` calls with keyword arguments and the names of
:data:`ALLOWED_NAMES` are accepted. Every problem raises :class:`UsageError` with one readable line.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import NoneType, UnionType
from typing import Any

import gymnasium as gym
import torch as th
import yaml
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import LinearSchedule
from torch import nn

from sb3_nsr.common.torch_layers import SmallCNN


def hyperparams_file(algo: str) -> Path:
    """The shipped ``hyperparams/<algo>.yml`` (package data, so an installed wheel has it too)."""
    return Path(str(resources.files("hyperparams"))) / f"{algo}.yml"


#: Keys of a yaml entry that are not constructor arguments of the algorithm.
ZOO_KEYS = ("n_envs", "n_timesteps", "env_wrapper", "env_kwargs")
#: Constructor arguments that the CLI sets itself (or that make no sense in a yaml entry).
NOT_HYPERPARAMS = ("self", "env", "_init_setup_model")

ALLOWED_NAMES: dict[str, Any] = {
    "nn.ReLU": nn.ReLU,
    "nn.Tanh": nn.Tanh,
    "nn.ELU": nn.ELU,
    "nn.LeakyReLU": nn.LeakyReLU,
    "nn.SiLU": nn.SiLU,
    "nn.GELU": nn.GELU,
    "th.optim.Adam": th.optim.Adam,
    "th.optim.RMSprop": th.optim.RMSprop,
    "SmallCNN": SmallCNN,
    "FlattenExtractor": FlattenExtractor,
}
_NAMES_OF = {id(obj): name for name, obj in ALLOWED_NAMES.items()}


class UsageError(Exception):
    """Bad input from the user: the CLI prints ``error: <message>`` and exits with status 2."""


# ----------------------------------------------------------------------------------------------- safe parsing
def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _convert(node: ast.AST, text: str, names: bool) -> Any:
    def refuse(what: str) -> UsageError:
        return UsageError(f"{what} {ast.get_source_segment(text, node)!r} is not allowed in {text!r}")

    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, NoneType)):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _convert(node.operand, text, names)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return -value if isinstance(node.op, ast.USub) else value
        raise refuse("the expression")
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_convert(item, text, names) for item in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        if any(key is None for key in node.keys):
            raise refuse("the expression")
        return {_convert(k, text, names): _convert(v, text, names) for k, v in zip(node.keys, node.values)}
    if names and isinstance(node, ast.Call) and _dotted(node.func) == "dict" and not node.args:
        if any(kw.arg is None for kw in node.keywords):
            raise refuse("the expression")
        return {kw.arg: _convert(kw.value, text, names) for kw in node.keywords}
    if names and _dotted(node) in ALLOWED_NAMES:
        return ALLOWED_NAMES[_dotted(node)]
    if isinstance(node, (ast.Name, ast.Attribute)):
        raise refuse("the name")
    if isinstance(node, ast.Call):
        raise refuse("the call")
    raise refuse("the expression")


def parse_value(text: str, names: bool = True) -> Any:
    """
    Read a Python-like value without ``eval``: literals, ``dict(k=v, ...)`` and the names of
    :data:`ALLOWED_NAMES` (only literals when ``names`` is false).

    :raise UsageError: naming the offending text
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise UsageError(f"cannot parse {text!r}") from None
    return _convert(tree.body, text.strip(), names)


def parse_cli_value(text: str) -> Any:
    """A ``k:v`` value from the command line: a literal if it reads as one, the text itself otherwise."""
    try:
        return parse_value(text, names=False)
    except UsageError:
        return text


def parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """``policy_kwargs`` from a yaml entry: a mapping as it is, or a string such as ``"dict(net_arch=[64])"``."""
    if value is None:
        return {}
    if isinstance(value, str):
        value = parse_value(value)
    if not isinstance(value, dict):
        raise UsageError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {value!r}")
    return value


def format_value(value: Any) -> str:
    """Inverse of :func:`parse_value` for what it returns (used to print yaml entries)."""
    if isinstance(value, dict):
        if all(isinstance(k, str) and k.isidentifier() for k in value):
            return "dict(" + ", ".join(f"{k}={format_value(v)}" for k, v in value.items()) + ")"
        return "{" + ", ".join(f"{format_value(k)}: {format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ("," if len(value) == 1 else "") + ")"
    if id(value) in _NAMES_OF:
        return _NAMES_OF[id(value)]
    return repr(value)


# ----------------------------------------------------------------------------------------------- yaml files
def load_entry(algo: str, env_id: str, conf_file: str | None = None) -> dict[str, Any]:
    """The entry of ``env_id`` (or ``default``) in ``hyperparams/<algo>.yml`` (or ``conf_file``)."""
    path = Path(conf_file) if conf_file else hyperparams_file(algo)
    if not path.is_file():
        raise UsageError(f"hyperparameter file {str(path)!r} not found")
    try:
        with open(path) as f:
            content = yaml.safe_load(f)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark else ""
        raise UsageError(f"malformed yaml in {str(path)!r}{where}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(content, dict) or not all(isinstance(v, dict) for v in content.values()):
        raise UsageError(f"{str(path)!r} must map env ids (and 'default') to mappings of hyperparameters")
    if env_id in content:
        return dict(content[env_id])
    if "default" in content:
        return dict(content["default"])
    raise UsageError(f"{str(path)!r} has neither an entry for {env_id!r} nor a 'default' entry")


# ----------------------------------------------------------------------------------------------- type checks
def constructor_hints(algo_class: type) -> dict[str, Any]:
    """Each constructor argument's annotation (resolved where possible, else ``Any``), defaults' types as fallback."""
    hints = {}
    func = algo_class.__init__
    module = vars(sys.modules[func.__module__])
    namespace = {**vars(typing), "th": th, **module}
    for name, param in inspect.signature(func).parameters.items():
        if name in NOT_HYPERPARAMS or param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
            continue
        annotation = param.annotation
        if isinstance(annotation, str):
            try:  # library source text (what typing.get_type_hints evaluates), never user input
                annotation = eval(annotation, namespace)  # noqa: S307
            except Exception:
                annotation = param.empty
        if annotation is param.empty:
            annotation = Any if param.default in (param.empty, None) else type(param.default)
        hints[name] = annotation
    return hints


def accepts(value: Any, annotation: Any) -> bool:
    """Whether ``value`` fits ``annotation``, as far as can sensibly be checked."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation is Any or isinstance(annotation, (typing.TypeVar, str)):
        return True
    if origin in (typing.Union, UnionType):
        return any(accepts(value, arg) for arg in args)
    if annotation in (None, NoneType):
        return value is None
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if not args or (len(args) == 2 and args[1] is Ellipsis):
            return all(accepts(v, args[0]) for v in value) if args else True
        return len(args) == len(value) and all(accepts(v, a) for v, a in zip(value, args))
    if origin is type:
        return isinstance(value, type) and (not args or not isinstance(args[0], type) or issubclass(value, args[0]))
    if origin is Callable or annotation is Callable:
        return callable(value) and not isinstance(value, type)
    if origin in (list, dict):
        return isinstance(value, origin)
    if isinstance(annotation, type):
        return isinstance(value, annotation)
    return True


def _coerce(value: Any, annotation: Any) -> Any:
    """Gentle conversions for what yaml and the command line give: ``"1e-3"`` -> 1e-3, 1e5 -> 100000, list -> tuple."""
    if accepts(value, annotation):
        return value
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return value
        return _coerce(number, annotation)
    if isinstance(value, float) and value.is_integer() and accepts(int(value), annotation):
        return int(value)
    if isinstance(value, list) and accepts(tuple(value), annotation):
        return tuple(value)
    return value


def _describe(annotation: Any) -> str:
    text = getattr(annotation, "__name__", None) if isinstance(annotation, type) else None
    text = text or str(annotation).replace("typing.", "").replace("collections.abc.", "")
    return text.replace("stable_baselines3.common.", "").replace("<class '", "").replace("'>", "")


def check_hyperparams(hyperparams: dict[str, Any], algo_class: type, algo: str, source: str) -> None:
    """Refuse unknown keys and values of the wrong type (after :func:`preprocess`'s conversions)."""
    hints = constructor_hints(algo_class)
    for key, value in hyperparams.items():
        if key in ZOO_KEYS:
            continue
        if key not in hints:
            known = ", ".join(sorted([*hints, *ZOO_KEYS]))
            raise UsageError(f"unknown hyperparameter {key!r} for {algo} ({source}); known: {known}")
        if not accepts(value, hints[key]):
            raise UsageError(
                f"hyperparameter {key}={format_value(value)} ({source}) should be {_describe(hints[key])}"
            )


# ----------------------------------------------------------------------------------------------- preprocessing
def linear_schedule(text: str) -> LinearSchedule:
    """``lin_<x>``: from x at the start to 0 at the end (the zoo's linear schedule)."""
    try:
        start = float(text[len("lin_") :])
    except ValueError:
        raise UsageError(f"bad linear schedule {text!r}: expected lin_<number>, e.g. lin_1e-3") from None
    return LinearSchedule(start, 0.0, 1.0)


def _import(path: str, what: str) -> Any:
    module_name, _, attr = path.rpartition(".")
    try:
        return getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError, ValueError):
        raise UsageError(f"cannot import {what} {path!r}") from None


def wrapper_list(spec: Any) -> list[tuple[type, dict[str, Any]]]:
    """``env_wrapper``: a dotted path, a list of them, or a mapping {path: kwargs} (entries of a list may be too)."""
    if spec is None:
        return []
    items = spec if isinstance(spec, list) else [spec]
    wrappers = []
    for item in items:
        if isinstance(item, str):
            item = {item: {}}
        if not isinstance(item, dict):
            raise UsageError(f"env_wrapper entries must be dotted paths or {{path: kwargs}}, got {item!r}")
        for path, kwargs in item.items():
            if kwargs is not None and not isinstance(kwargs, dict):
                raise UsageError(f"env_wrapper {path!r}: its keyword arguments must be a mapping, got {kwargs!r}")
            wrappers.append((_import(str(path), "env wrapper"), dict(kwargs or {})))
    return wrappers


class EnvWrapper:
    """Applies the ``env_wrapper`` list to an env (picklable, for ``SubprocVecEnv`` and ``make_vec_env``)."""

    def __init__(self, wrappers: list[tuple[type, dict[str, Any]]]) -> None:
        self.wrappers = wrappers

    def __call__(self, env: gym.Env) -> gym.Env:
        for wrapper_class, kwargs in self.wrappers:
            env = wrapper_class(env, **kwargs)
        return env


def preprocess(hyperparams: dict[str, Any], algo_class: type, algo: str, source: str) -> dict[str, Any]:
    """
    Turn an entry (yaml values, strings included) into constructor arguments plus the zoo's keys:
    ``lin_<x>`` schedules, ``policy_kwargs`` parsed, numbers read from strings, lists to tuples where a
    tuple is expected, ``env_wrapper`` imported. Refuses unknown keys and wrong types.
    """
    hints = constructor_hints(algo_class)
    out = dict(hyperparams)
    for key, value in out.items():
        if isinstance(value, str) and value.startswith("lin_"):
            out[key] = linear_schedule(value)
        elif key == "policy_kwargs":
            out[key] = parse_policy_kwargs(value)
        elif key in hints:
            out[key] = _coerce(value, hints[key])
    for key in ("n_envs", "n_timesteps"):
        if key in out:
            out[key] = _coerce(out[key], int)
            if not accepts(out[key], int) or out[key] < 1:
                raise UsageError(f"{key} ({source}) must be a positive integer, got {out[key]!r}")
    if not isinstance(out.get("env_kwargs") or {}, dict):
        raise UsageError(f"env_kwargs ({source}) must be a mapping, got {out['env_kwargs']!r}")
    check_hyperparams(out, algo_class, algo, source)
    policy = out.get("policy")
    aliases = getattr(algo_class, "policy_aliases", {})
    if isinstance(policy, str) and aliases and policy not in aliases:
        raise UsageError(f"unknown policy {policy!r} for {algo} ({source}); known: {', '.join(sorted(aliases))}")
    out["env_wrapper"] = EnvWrapper(wrapper_list(out.get("env_wrapper")))
    return out


@dataclass
class Entry:
    """
    A yaml entry, with ``-params`` over it, read for a model: what ``zoo.train`` and :func:`zoo.runs.shipped_run`
    build one from.

    :param saved: the entry and the params as given (``config.yml`` holds them)
    :param arguments: the algorithm's constructor arguments, ``policy`` included
    :param n_envs: the training envs
    :param n_timesteps: the budget (0: none given)
    :param env_kwargs: the env's keyword arguments
    :param env_wrapper: what wraps each env
    """

    saved: dict[str, Any]
    arguments: dict[str, Any]
    n_envs: int
    n_timesteps: int
    env_kwargs: dict[str, Any]
    env_wrapper: EnvWrapper


def read_entry(algo: str, algo_class: type, env_id: str, params: dict[str, Any] | None = None,
               conf_file: str | None = None) -> Entry:  # fmt: skip
    """
    ``env_id``'s entry of ``hyperparams/<algo>.yml`` (or of ``conf_file``) with ``params`` over it, each checked
    on its own first, so that an error names where the bad key came from.
    """
    raw = load_entry(algo, env_id, conf_file)
    preprocess(raw, algo_class, algo, str(Path(conf_file) if conf_file else hyperparams_file(algo)))
    params = dict(params or {})
    preprocess(params, algo_class, algo, "-params")
    saved = {**raw, **params}
    arguments = preprocess(saved, algo_class, algo, "-params")
    return Entry(saved, arguments, n_envs=arguments.pop("n_envs", 1), n_timesteps=arguments.pop("n_timesteps", 0),
                 env_kwargs=arguments.pop("env_kwargs", None) or {}, env_wrapper=arguments.pop("env_wrapper"))  # fmt: skip


def yaml_ready(value: Any) -> Any:
    """A value as plain yaml can hold it (tuples as lists, allowed classes by name)."""
    if isinstance(value, dict):
        return {k: yaml_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [yaml_ready(v) for v in value]
    if isinstance(value, (int, float, str, bool, NoneType)):
        return value
    return format_value(value)
