"""Parameter loading: YAML -> validated config dataclasses (the one loader of SEAL-py).

Every node and script describes its configuration as a ``@dataclass(kw_only=True)``
(so required and defaulted fields can mix in any order) whose fields are made with :func:`param` (unit, range, length and a one-line doc in the field metadata).
:func:`load_config` reads a node YAML in the ROS 2 layout::

    /node_name:            # or node_name, or /** (all nodes)
      ros__parameters:
        mass: 1.2          # fields of the dataclass; nested dataclasses are nested maps

or, with ``section=None``, a plain mapping (scenario files). Validation raises
``ValueError`` whose message names the file and the dotted field path, for:
malformed YAML, a duplicate key, a missing required field, an unknown key, a wrong type
(a bool is never a number, a float is never an int), NaN/Inf, a value out of range, a
list of the wrong length, a string not among the allowed choices.

Bounds: every numeric field states its range in :func:`param` (``lo``/``hi``/``gt``/``lt``);
on top of that no number beyond +-:data:`MAX_MAGNITUDE` is accepted unless the field's own
bounds reach further (huge values overflow the numerics downstream instead of failing here).
Files: :func:`read_text_file` reads only regular files (a FIFO or ``/dev/zero`` would block
or never end) of at most :data:`MAX_FILE_BYTES`, as UTF-8; YAML nesting deeper than
:data:`MAX_DEPTH` is refused.

Nodes call :func:`declare_node_config`: each scalar/list field becomes a ROS
parameter (dotted names for nested dataclasses) whose default is the YAML value, so
``--ros-args -p name:=value`` overrides the file, and the result is validated the
same way. The ROS side (descriptors, the on-set callback) lives in
:mod:`seal_msgs_py.ros_params`; this module imports nothing of ROS.
"""
from __future__ import annotations

import dataclasses
import math
import os
import stat
import sys
import typing
from pathlib import Path
from typing import Any

import yaml

REQUIRED = dataclasses.MISSING
MAX_MAGNITUDE = 1e6  # largest |number| a field accepts unless its own bounds allow more
MAX_FILE_BYTES = 4 * 1024 * 1024  # largest configuration / scenario file read [bytes]
MAX_DEPTH = 64  # deepest nesting of mappings and lists in a YAML file


def param(default=REQUIRED, *, unit: str = "", lo=None, hi=None, gt=None, lt=None, length=None,
          choices=None, doc: str = "", allow_inf: bool = False):
    """A dataclass field with validation metadata.

    default: the default value (lists are copied per instance); omit it to make the field required.
    unit: SI unit shown in docs and errors ("" for dimensionless).
    lo/hi: inclusive bounds; gt/lt: exclusive bounds (applied to every element of a list).
    length: required list length; choices: allowed values of a string.
    allow_inf: accept +-inf (e.g. "no limit"; +inf skips the upper bounds); NaN is never accepted.
    """
    meta = dict(unit=unit, lo=lo, hi=hi, gt=gt, lt=lt, length=length, choices=choices, doc=doc,
                allow_inf=allow_inf)
    if default is REQUIRED:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: _deepcopy(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _deepcopy(x):
    if isinstance(x, list):
        return [_deepcopy(i) for i in x]
    if isinstance(x, dict):
        return {k: _deepcopy(v) for k, v in x.items()}
    return x


class _Err:
    def __init__(self, source: str):
        self.source = source

    def __call__(self, path: str, msg: str) -> ValueError:
        where = f"field '{path}'" if path else "top level"
        return ValueError(f"{self.source}: {where}: {msg}")


def _short(val) -> str:
    r = repr(val)
    return r if len(r) <= 40 else f"{r[:20]}...({len(r)} characters)"


def _check_number(val, path, meta, err, is_int: bool):
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise err(path, f"expected {'an integer' if is_int else 'a number'}, got {type(val).__name__} {_short(val)}")
    if isinstance(val, float) and math.isnan(val):
        raise err(path, "NaN is not allowed")
    if isinstance(val, float) and math.isinf(val) and not (meta.get("allow_inf") and not is_int):
        raise err(path, "Inf is not allowed")
    if is_int and isinstance(val, float) and not val.is_integer():
        raise err(path, f"expected an integer, got {val!r}")
    # the bounds are compared before any conversion: an int may be too large for a float
    unit = f" {meta.get('unit')}" if meta.get("unit") else ""
    lo, hi, gt, lt = meta.get("lo"), meta.get("hi"), meta.get("gt"), meta.get("lt")
    if val == math.inf:  # allowed (allow_inf) +inf means "no limit": only the lower bounds apply
        hi = lt = None
    if lo is not None and val < lo:
        raise err(path, f"{_short(val)}{unit} is below the minimum {lo}{unit}")
    if hi is not None and val > hi:
        raise err(path, f"{_short(val)}{unit} is above the maximum {hi}{unit}")
    if gt is not None and not val > gt:
        raise err(path, f"{_short(val)}{unit} must be > {gt}{unit}")
    if lt is not None and not val < lt:
        raise err(path, f"{_short(val)}{unit} must be < {lt}{unit}")
    if isinstance(val, int) or math.isfinite(val):
        top = max([MAX_MAGNITUDE] + [abs(b) for b in (hi, lt) if b is not None and math.isfinite(b)])
        bottom = max([MAX_MAGNITUDE] + [abs(b) for b in (lo, gt) if b is not None and math.isfinite(b)])
        if val > top or val < -bottom:
            raise err(path, f"{_short(val)}{unit} is beyond the largest accepted magnitude ({-bottom:g} .. {top:g}{unit})")
    return int(val) if is_int else float(val)


def _convert(val, tp, path: str, meta: dict, err: _Err):
    origin = typing.get_origin(tp)
    if origin is typing.Union:  # Optional[X]
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if val is None:
            return None
        return _convert(val, args[0], path, meta, err)
    if dataclasses.is_dataclass(tp):
        if not isinstance(val, dict):
            raise err(path, f"expected a mapping, got {type(val).__name__}")
        return _build(tp, val, path, err)
    if origin in (list, tuple) or tp in (list, tuple):
        if not isinstance(val, (list, tuple)):
            raise err(path, f"expected a list, got {type(val).__name__} {val!r}")
        n = meta.get("length")
        if n is not None and len(val) != n:
            raise err(path, f"expected a list of {n} values, got {len(val)}")
        args = typing.get_args(tp)
        item_tp = args[0] if args else Any
        item_meta = {k: v for k, v in meta.items() if k != "length"}
        return [_convert(v, item_tp, f"{path}[{i}]", item_meta, err) for i, v in enumerate(val)]
    if origin is dict or tp is dict:
        if not isinstance(val, dict):
            raise err(path, f"expected a mapping, got {type(val).__name__}")
        return val
    if tp is bool:
        if not isinstance(val, bool):
            raise err(path, f"expected true/false, got {val!r}")
        return val
    if tp is float:
        return _check_number(val, path, meta, err, is_int=False)
    if tp is int:
        return _check_number(val, path, meta, err, is_int=True)
    if tp is str:
        if not isinstance(val, str):
            raise err(path, f"expected a string, got {type(val).__name__} {val!r}")
        ch = meta.get("choices")
        if ch and val not in ch:
            raise err(path, f"{val!r} is not one of {list(ch)}")
        return val
    if tp is Any:
        return val
    raise err(path, f"unsupported field type {tp!r}")


def _build(cls, data: dict, prefix: str, err: _Err):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        moved = getattr(cls, "MOVED_KEYS", {})  # {old key: where it went} of a config class whose layout changed
        for key in unknown:
            if key in moved:
                raise err(f"{prefix + '.' if prefix else ''}{key}", f"no longer a key here: {moved[key]}")
        where = f" in '{prefix}'" if prefix else ""
        raise err(f"{prefix + '.' if prefix else ''}{unknown[0]}",
                  f"unknown key{where} (known keys: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        path = f"{prefix}.{name}" if prefix else name
        if name not in data:
            if f.default is REQUIRED and f.default_factory is REQUIRED:
                unit = f" [{f.metadata['unit']}]" if f.metadata.get("unit") else ""
                raise err(path, f"missing required key{unit}")
            continue
        kwargs[name] = _convert(data[name], hints[name], path, dict(f.metadata), err)
    try:
        return cls(**kwargs)
    except ValueError as e:  # cross-field checks in __post_init__
        raise err(prefix, str(e)) from None


def config_from_dict(cls, data: dict, source: str = "<dict>"):
    """Build and validate a config dataclass ``cls`` from a (nested) mapping."""
    err = _Err(source)
    if not isinstance(data, dict):
        raise err("", f"expected a mapping, got {type(data).__name__}")
    return _build(cls, data, "", err)


def read_text_file(path, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes.

    Raises ValueError naming the file if it cannot be opened, is not a regular file (a FIFO,
    a device such as ``/dev/zero``, a directory: opened without blocking, then refused), is
    larger than ``limit`` or is not UTF-8.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as e:
        raise ValueError(f"{p}: cannot read: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{p}: not a regular file")
        if st.st_size > limit:
            raise ValueError(f"{p}: file is {st.st_size} bytes, larger than the limit of {limit} bytes")
        chunks, n = [], 0
        while n <= limit:
            b = os.read(fd, min(1 << 16, limit + 1 - n))
            if not b:
                break
            chunks.append(b)
            n += len(b)
    except OSError as e:
        raise ValueError(f"{p}: cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)
    if n > limit:
        raise ValueError(f"{p}: file is larger than the limit of {limit} bytes")
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{p}: not UTF-8 text (byte {e.start}: {e.reason})") from None


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (PyYAML keeps the last silently)."""


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # '<<' merges are PyYAML's business (their keys may be overridden)
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(None, None, "a mapping key must be a scalar",
                                                    key_node.start_mark) from None
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {_short(key)} (first on line {first.line + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _depth(data) -> int:
    """Deepest nesting of lists/mappings in ``data`` (iterative; aliases counted once per node)."""
    best, stack, seen = 0, [(data, 1)], set()
    while stack:
        x, d = stack.pop()
        if isinstance(x, (dict, list)):
            if (id(x), d) in seen or d > MAX_DEPTH + 1:
                continue
            seen.add((id(x), d))
            best = max(best, d)
            stack.extend((v, d + 1) for v in (x.values() if isinstance(x, dict) else x))
    return best


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML text (see :func:`read_yaml`); errors are ValueErrors naming ``source``."""
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as e:  # one line: where, then what
        m = e.problem_mark or e.context_mark
        where = f"line {m.line + 1}, column {m.column + 1}: " if m is not None else ""
        what = " ".join(str(e.problem or e.context or "").split())
        raise ValueError(f"{source}: malformed YAML: {where}{what}") from None
    except yaml.YAMLError as e:
        raise ValueError(f"{source}: malformed YAML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise ValueError(f"{source}: malformed YAML: nested deeper than {MAX_DEPTH} levels") from None
    if _depth(data) > MAX_DEPTH:
        raise ValueError(f"{source}: malformed YAML: nested deeper than {MAX_DEPTH} levels")
    return data


def read_yaml(path) -> Any:
    """Parse a YAML file (:func:`read_text_file`, then safe YAML without duplicate keys);
    every problem (missing, not a regular file, too large, not UTF-8, malformed, duplicate
    key, too deeply nested) raises ValueError naming the file."""
    return parse_yaml(read_text_file(path), str(Path(path)))


def ros_parameters_section(data: Any, source: str, node_name: str | None = None) -> dict:
    """The ``ros__parameters`` mapping of a ROS 2 parameter file.

    Looks for ``/node_name``, ``node_name`` and ``/**`` (in that order); with ``node_name``
    None the file must hold exactly one node section.
    """
    err = _Err(source)
    if not isinstance(data, dict) or not data:
        raise err("", "expected a ROS 2 parameter file ('/node_name: ros__parameters: ...')")
    if node_name is None:
        if len(data) != 1:
            raise err("", f"expected one node section, found {sorted(map(str, data))}")
        key = next(iter(data))
    else:
        bare = node_name.lstrip("/")
        for key in (f"/{bare}", bare, "/**"):
            if key in data:
                break
        else:
            raise err("", f"no section for node '{bare}' (found {sorted(map(str, data))})")
    sec = data[key]
    if not isinstance(sec, dict) or "ros__parameters" not in sec:
        raise err(str(key), "expected a 'ros__parameters' mapping")
    extra = sorted(set(sec) - {"ros__parameters"})
    if extra:
        raise err(f"{key}.{extra[0]}", "unknown key beside 'ros__parameters'")
    params = sec["ros__parameters"]
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise err(f"{key}.ros__parameters", "expected a mapping")
    return params


def load_config(cls, path, node_name: str | None = None, section: str | None = "ros",
                overrides: dict | None = None):
    """Load and validate ``cls`` from a YAML file.

    section: ``"ros"`` for the ROS 2 parameter-file layout (``node_name`` selects the
    section), ``None`` for a plain mapping. overrides: nested or dotted-key mapping merged
    over the file's values before validation.
    """
    source = str(path)
    data = read_yaml(path)
    if section == "ros":
        data = ros_parameters_section(data, source, node_name)
    elif data is None:
        data = {}
    if overrides is not None and not isinstance(overrides, dict):
        raise ValueError(f"{source}: overrides: expected a mapping of field -> value, got "
                         f"{type(overrides).__name__} {_short(overrides)}")
    if overrides:
        if not isinstance(data, dict):
            raise ValueError(f"{source}: top level: expected a mapping")
        data = merge(data, unflatten(overrides))
    return config_from_dict(cls, data, source)


def parse_overrides(text: str, source: str = "overrides") -> dict | None:
    """A JSON mapping of config overrides (``'{"wind.mean": [0, 5, 0]}'``); "" gives None.

    Bad JSON or JSON that is not a mapping is a ValueError naming ``source`` (the parameter
    or option it came from)."""
    import json

    if not text:
        return None
    try:
        val = json.loads(text)
    except ValueError as e:
        raise ValueError(f"{source}: not JSON ({e}): {_short(text)}") from None
    if not isinstance(val, dict):
        raise ValueError(f"{source}: expected a JSON mapping of field -> value, got {type(val).__name__} {_short(val)}")
    return val


def merge(base: dict, over: dict) -> dict:
    """Recursive merge of nested mappings; values of ``over`` win."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def unflatten(flat: dict) -> dict:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}`` (nested mappings pass through)."""
    out: dict = {}
    for key, val in flat.items():
        parts = str(key).split(".")
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        if isinstance(val, dict) and isinstance(d.get(parts[-1]), dict):
            d[parts[-1]] = merge(d[parts[-1]], val)
        else:
            d[parts[-1]] = val
    return out


def to_dict(cfg) -> dict:
    """Nested plain-Python mapping of a config dataclass (the inverse of config_from_dict)."""
    return dataclasses.asdict(cfg)


def flatten(data: dict, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``. Lists (of scalars or mappings) are kept as leaves."""
    out = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _ros_parameterizable(value) -> bool:
    if isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, list) and value:
        kinds = {bool if isinstance(v, bool) else type(v) for v in value}
        return len(kinds) == 1 and kinds <= {bool, int, float, str}
    return False


def config_fields(cls, prefix: str = "") -> dict[str, tuple[Any, dict]]:
    """Every leaf field of the config dataclass ``cls``: dotted name -> (type, metadata).

    Nested dataclasses are walked (``inner.gain``); ``Optional[X]`` gives ``X``.
    """
    out: dict[str, tuple[Any, dict]] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        if typing.get_origin(tp) is typing.Union:
            tp = next(a for a in typing.get_args(tp) if a is not type(None))
        if dataclasses.is_dataclass(tp):
            out.update(config_fields(tp, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = (tp, dict(f.metadata))
    return out


def accepted_range(meta: dict, is_int: bool) -> tuple[float, float] | None:
    """The inclusive (lowest, highest) number a field accepts, or None if +-inf is allowed.

    From the field's bounds and :data:`MAX_MAGNITUDE` as :func:`_check_number` applies them;
    an exclusive bound is the nearest integer inside it for an int field and the bound itself
    for a float field (the validation still refuses the bound: see :func:`field_constraints`).
    """
    if meta.get("allow_inf") and not is_int:
        return None
    lo, hi, gt, lt = meta.get("lo"), meta.get("hi"), meta.get("gt"), meta.get("lt")
    top = max([MAX_MAGNITUDE] + [abs(b) for b in (hi, lt) if b is not None and math.isfinite(b)])
    bottom = max([MAX_MAGNITUDE] + [abs(b) for b in (lo, gt) if b is not None and math.isfinite(b)])
    low, high = -bottom, top
    if lo is not None:
        low = max(low, lo)
    if gt is not None:
        low = max(low, math.floor(gt) + 1 if is_int else gt)
    if hi is not None:
        high = min(high, hi)
    if lt is not None:
        high = min(high, math.ceil(lt) - 1 if is_int else lt)
    if is_int:
        low, high = math.ceil(low), math.floor(high)
    return low, high


def field_constraints(meta: dict) -> str:
    """The field's rules in words (``"> 0 s, <= 1000 s; list of 3"``), "" if it has none."""
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    parts = [f"{op} {meta[k]:g}{unit}" for k, op in (("gt", ">"), ("lo", ">="), ("lt", "<"), ("hi", "<="))
             if meta.get(k) is not None]
    out = ", ".join(parts)
    if meta.get("allow_inf"):
        out += ("; " if out else "") + "inf allowed (no limit)"
    if meta.get("length") is not None:
        out += ("; " if out else "") + f"list of {meta['length']}"
    if meta.get("choices"):
        out += ("; " if out else "") + f"one of {list(meta['choices'])}"
    return out


def field_description(meta: dict) -> str:
    """One line for a parameter's description: the doc and the unit if it has one (``"tick rate [Hz]"``)."""
    doc = meta.get("doc") or ""
    unit = f"[{meta['unit']}]" if meta.get("unit") else ""
    return f"{doc} {unit}".strip()


def declare_node_config(node, cls, path, node_name: str | None = None, live=None):
    """Declare ``cls``'s fields as ROS parameters of ``node`` (defaults from ``path``) and load them.

    Returns the validated config. Each parameter gets a descriptor from its :func:`param`
    metadata (description with unit, ranges, read-only unless live) and a run-time change is
    refused with a reason unless the field is in ``live`` (a mapping of dotted field name ->
    ``callback(new_config)``, applied after the new values validated like the YAML). The
    implementation is :func:`seal_msgs_py.ros_params.declare_node_config` (ROS-facing; this
    module stays free of ROS imports).
    """
    from .ros_params import declare_node_config as declare

    return declare(node, cls, path, node_name=node_name, live=live)


def package_share(package: str) -> Path:
    """The ``share/<package>`` folder of an installed package (config, scenarios).

    Tries, in order: the ament index (colcon / ROS install), ``<sys.prefix>/share/<package>``
    (pip install), and the source tree next to the imported module (editable install).
    Raises ValueError if none holds the package's ``package.xml``.
    """
    candidates = []
    try:  # a ROS install: AMENT_PREFIX_PATH is set
        from ament_index_python.packages import get_package_share_directory

        if os.environ.get("AMENT_PREFIX_PATH"):
            candidates.append(Path(get_package_share_directory(package)))
    except Exception:  # noqa: BLE001 - not installed through ament, fall through
        pass
    mod = sys.modules.get(package)
    if mod is None:
        try:
            mod = __import__(package)
        except ImportError:
            mod = None
    if mod is not None and getattr(mod, "__file__", None):
        candidates.append(Path(mod.__file__).resolve().parent.parent)
    candidates.append(Path(sys.prefix) / "share" / package)
    for c in candidates:
        if (c / "package.xml").is_file():
            return c
    raise ValueError(f"cannot find the share folder of package '{package}' (looked in {[str(c) for c in candidates]})")


def package_config(package: str, filename: str) -> Path:
    """Path of ``config/<filename>`` of ``package`` (see :func:`package_share`)."""
    p = package_share(package) / "config" / filename
    if not p.is_file():
        raise ValueError(f"package '{package}' has no config file '{filename}' ({p})")
    return p
