"""YAML -> spec: safe loading with line numbers, `extends:` deep merge, `--set` overrides, error lines, hashes."""

from __future__ import annotations

import copy
import re
import types
from pathlib import Path
from typing import Annotated, Any, TypeVar, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, Tag, TypeAdapter, ValidationError

from hilma.errors import HilmaUserError, choices
from hilma.spec.base import FieldPathError
from hilma.spec.yaml_guard import YamlLimitError, compose, read_yaml_text

Located = dict[tuple, tuple[str, int]]  # data path -> (file, line)
M = TypeVar("M", bound=BaseModel)

SET_SOURCE = "--set"


# ---------------------------------------------------------------- YAML with locations


def _load_yaml_located(path: Path) -> tuple[Any, Located]:
    text = read_yaml_text(path)
    try:
        node, loader = compose(text)
    except yaml.YAMLError as exc:
        line, problem = yaml_error_location(exc)
        raise HilmaUserError(f"{path}:{line}: <yaml>: malformed YAML: {problem}") from None
    except YamlLimitError as exc:
        raise HilmaUserError(f"{path}:{exc.line}: <yaml>: {exc.message}") from None
    if node is None:  # no document: nothing but blank lines and comments
        raise HilmaUserError(f"{path}:1: <root>: the file is empty (only blank lines or comments)")
    locations: Located = {}
    return _construct(node, (), str(path), locations, loader), locations


def yaml_error_location(exc: yaml.YAMLError) -> tuple[int, str]:
    """(1-based line, message) of a YAML syntax error, at the line where the mistake is.

    PyYAML's `problem_mark` is where the parser gave up, its `context_mark` where the construct it was reading
    began. For an unclosed quote the parser gives up at the end of the file, for an unclosed bracket at the
    first line that cannot be inside one, and for a `key value` line missing its ':' on the line after: there
    the mistake is at the context mark. Elsewhere (a bad indent, a tab, a stray ':') it is at the problem mark.
    """
    cm, pm = getattr(exc, "context_mark", None), getattr(exc, "problem_mark", None)
    context, problem = getattr(exc, "context", None) or "", getattr(exc, "problem", None) or ""
    if not problem:
        problem = (str(exc).splitlines() or ["malformed"])[0]
    if cm is not None and pm is not None and cm.line != pm.line:
        at, later = cm.line + 1, pm.line + 1
        if "quoted scalar" in context and "end of stream" in problem:
            return at, f"a quoted string starts on this line and is never closed (the file ends on line {later})"
        if "simple key" in context:
            return at, f"{problem} on this line (a `key: value` line without its ':'?)"
        if context.startswith("while parsing a flow") and ("<stream end>" in problem or "got ':'" in problem):
            bracket = "[" if "sequence" in context else "{"
            closer = "]" if bracket == "[" else "}"
            found = f"the file ends on line {later}" if "<stream end>" in problem else f"{problem} on line {later}"
            return at, f"a '{bracket}' opened on this line is never closed with '{closer}' ({found})"
    line = pm.line + 1 if pm is not None else cm.line + 1 if cm is not None else 1
    if "'\\t'" in problem:
        problem = "a tab character: YAML indents (and separates `key: value`) with spaces, never tabs"
    elif problem == "mapping values are not allowed here":
        problem += " (a value holding ': ' needs quotes; or this line is indented deeper than the one above)"
    elif context.startswith("while parsing a block") and "expected <block end>" in problem:
        problem = f"{problem} (this line's indentation does not match the lines above it)"
    return line, problem


def _construct(node, at: tuple, file: str, locations: Located, loader) -> Any:
    locations[at] = (file, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict = {}
        for key_node, value_node in node.value:
            if key_node.tag == MERGE_TAG:
                raise HilmaUserError(f"{file}:{key_node.start_mark.line + 1}: <yaml>: merge keys (`<<:`) are not "
                                     "supported: repeat the fields, or share them with an anchor per field or "
                                     "with `extends:`")
            key = _scalar(key_node, file, loader)
            if not isinstance(key, (str, int)):
                raise HilmaUserError(f"{file}:{key_node.start_mark.line + 1}: <yaml>: keys must be names")
            if key in out:
                dotted = ".".join(map(str, at + (key,)))
                raise HilmaUserError(f"{file}:{key_node.start_mark.line + 1}: {dotted}: duplicate key")
            out[key] = _construct(value_node, at + (key,), file, locations, loader)
            locations[at + (key,)] = (file, key_node.start_mark.line + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, at + (i,), file, locations, loader) for i, v in enumerate(node.value)]
    return _scalar(node, file, loader)


MERGE_TAG = "tag:yaml.org,2002:merge"


def _scalar(node, file: str, loader) -> Any:
    """A scalar node's value; a tag the safe loader has no constructor for is the user's line, not a traceback."""
    try:
        return loader.construct_object(node, deep=True)
    except yaml.constructor.ConstructorError as exc:
        raise HilmaUserError(f"{file}:{node.start_mark.line + 1}: <yaml>: {exc.problem}") from None


# ---------------------------------------------------------------- extends + merge


def _is_named_list(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(i, dict) and "name" in i for i in x)


def _merge(base: Any, over: Any, base_loc: Located, over_loc: Located, at: tuple, out_loc: Located) -> Any:
    """Deep merge `over` onto `base`; dicts merge, lists of named dicts merge by name, the rest replaces."""
    if isinstance(base, dict) and isinstance(over, dict):
        merged = {}
        for key in list(base) + [k for k in over if k not in base]:
            if key in over and key in base:
                merged[key] = _merge(base[key], over[key], base_loc, over_loc, at + (key,), out_loc)
            elif key in over:
                merged[key] = _relocate(over[key], over_loc, at + (key,), at + (key,), out_loc)
            else:
                merged[key] = _relocate(base[key], base_loc, at + (key,), at + (key,), out_loc)
        _copy_loc(over_loc if at in over_loc else base_loc, at, at, out_loc)
        return merged
    if _is_named_list(base) and _is_named_list(over):
        index = {item["name"]: i for i, item in enumerate(base)}
        merged_list = []
        for i, item in enumerate(base):
            match = next((j for j, o in enumerate(over) if o["name"] == item["name"]), None)
            if match is None:
                merged_list.append(_relocate(item, base_loc, at + (i,), at + (len(merged_list),), out_loc))
            else:
                sub_over_loc = _shift(over_loc, at + (match,), at + (len(merged_list),))
                sub_base_loc = _shift(base_loc, at + (i,), at + (len(merged_list),))
                merged_list.append(
                    _merge(item, over[match], sub_base_loc, sub_over_loc, at + (len(merged_list),), out_loc)
                )
        for j, o in enumerate(over):
            if o["name"] not in index:
                merged_list.append(_relocate(o, over_loc, at + (j,), at + (len(merged_list),), out_loc))
        _copy_loc(over_loc, at, at, out_loc)
        return merged_list
    return _relocate(over, over_loc, at, at, out_loc)


def _shift(locations: Located, old: tuple, new: tuple) -> Located:
    n = len(old)
    return {new + k[n:]: v for k, v in locations.items() if k[:n] == old}


def _relocate(value: Any, src_loc: Located, old: tuple, new: tuple, out_loc: Located) -> Any:
    n = len(old)
    for k, v in src_loc.items():
        if k[:n] == old:
            out_loc[new + k[n:]] = v
    return value


def _copy_loc(src_loc: Located, old: tuple, new: tuple, out_loc: Located) -> None:
    if old in src_loc:
        out_loc[new] = src_loc[old]


def load_document(path: str | Path, _seen: tuple[Path, ...] = ()) -> tuple[dict, Located]:
    """Load a YAML file, resolving `extends:` (a path or list of paths relative to the file)."""
    path = Path(path)
    resolved = path.resolve()
    if resolved in _seen:
        raise HilmaUserError(f"{path}:1: extends: circular extends ({' -> '.join(str(p) for p in _seen)})")
    data, locations = _load_yaml_located(path)
    if not isinstance(data, dict):
        line = locations.get((), (str(path), 1))[1]
        what = "a list" if isinstance(data, list) else "empty (null)" if data is None else f"a {type(data).__name__}"
        raise HilmaUserError(f"{path}:{line}: <root>: a spec file must be a mapping of fields (`name: value` "
                             f"lines), this one is {what}")
    parents = data.pop("extends", None)
    if parents is None:
        return data, locations
    if isinstance(parents, str):
        parents = [parents]
    if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
        line = locations.get(("extends",), (str(path), 1))[1]
        raise HilmaUserError(f"{path}:{line}: extends: must be a file path or a list of file paths")
    merged: dict = {}
    merged_loc: Located = {}
    for parent in parents:
        parent_path = (path.parent / parent) if not Path(parent).is_absolute() else Path(parent)
        if not parent_path.exists():
            line = locations.get(("extends",), (str(path), 1))[1]
            raise HilmaUserError(f"{path}:{line}: extends: base file {parent} not found")
        pdata, ploc = load_document(parent_path, _seen + (resolved,))
        out_loc: Located = {}
        merged = _merge(merged, pdata, merged_loc, ploc, (), out_loc)
        merged_loc = out_loc
    out_loc = {}
    merged = _merge(merged, data, merged_loc, locations, (), out_loc)
    return merged, out_loc


# ---------------------------------------------------------------- --set overrides


def apply_overrides(data: dict, locations: Located, overrides: list[str]) -> dict:
    """Apply `a.b.c=value` overrides; a list element is addressed by index or by its `name`."""
    data = copy.deepcopy(data)
    for text in overrides:
        if "=" not in text:
            raise HilmaUserError(f"{SET_SOURCE}: {text}: expected KEY=VALUE")
        key, raw = text.split("=", 1)
        try:
            value: Any = ""
            if raw.strip():
                node, loader = compose(raw)
                value = None if node is None else loader.construct_document(node)
        except yaml.YAMLError:
            raise HilmaUserError(f"{SET_SOURCE}: {key}: value {raw!r} is not valid YAML") from None
        except YamlLimitError as exc:
            raise HilmaUserError(f"{SET_SOURCE}: {key}: {exc.message}") from None
        if not [p for p in key.strip().split(".") if p]:
            raise HilmaUserError(f"{SET_SOURCE}: {text}: empty key")
        set_path(data, locations, key, value)
    return data


def set_path(data: dict, locations: Located, key: str, value: Any, source: tuple[str, int] = (SET_SOURCE, 0),
             what: str = SET_SOURCE) -> tuple:
    """Set the field `key` (`a.b.c`, list items by index or `name`) of `data` in place to `value`; its
    location becomes `source`. Returns the data path set. `what` starts error lines (`--set`, `--sweep`)."""
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise HilmaUserError(f"{what}: {key}: empty key")
    node: Any = data
    at: tuple = ()
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            idx = _list_index(node, part)
            if idx is None:
                names = [i["name"] for i in node if isinstance(i, dict) and isinstance(i.get("name"), str)]
                valid = names if names else [str(i) for i in range(len(node))]
                raise HilmaUserError(f"{what}: {key}: no list item {part!r} in {dotted(at, data)}"
                                     + choices(part, valid, "names" if names else "indices"))
            at += (idx,)
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            at += (part,)
            if last:
                node[part] = value
            else:
                if part not in node:
                    locations[at] = source  # a mapping made by this override: its errors are the override's
                node = node.setdefault(part, {})
        else:
            raise HilmaUserError(f"{what}: {key}: {dotted(at, data)} is not a mapping")
    for k in [k for k in locations if k[: len(at)] == at]:
        del locations[k]
    locations[at] = source
    return at


def _list_index(items: list, part: str) -> int | None:
    if part.isdigit() and int(part) < len(items):
        return int(part)
    for i, item in enumerate(items):
        if isinstance(item, dict) and item.get("name") == part:
            return i
    return None


# ---------------------------------------------------------------- validation and error lines


def _data_path(data: Any, loc: tuple, last_is_field: bool = False) -> tuple:
    """Map a pydantic error location onto the data (dropping union tags pydantic inserts). With
    `last_is_field` (a missing field, or a validator naming one) the last part is a field name, never a tag."""
    path: tuple = ()
    node = data
    for i, part in enumerate(loc):
        if last_is_field and i == len(loc) - 1:
            path += (part,)
        elif isinstance(node, dict) and part in node:
            node = node[part]
            path += (part,)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
            path += (part,)
        elif isinstance(node, dict) and isinstance(part, str) and node.get("kind", part) == part:
            continue  # a union's tag (explicit, or the default kind when none is written)
        else:
            path += (part,)
            node = None
    return path


def location(locations: Located, path: tuple, fallback: str) -> str:
    """`FILE:LINE` of a data path, or of the nearest enclosing one that is written (`--set` for overrides)."""
    for n in range(len(path), -1, -1):
        if path[:n] in locations:
            file, line = locations[path[:n]]
            return file if file.startswith("--") else f"{file}:{line}"  # --set, --sweep: no line
    return f"{fallback}:1"


def dotted(path: tuple, data: Any = None) -> str:
    """`stages.base_planner.budget.num_envs`: a field path as the user writes it. With `data`, a list item
    that has a `name` is called by it (`--set` takes it so, and after `extends:` merges lists by name, the
    merged index is not the index in any file); other list items by index, `critic_hidden[0]`."""
    out, node = "", data
    for p in path:
        name = None
        if isinstance(p, int) and isinstance(node, list) and 0 <= p < len(node):
            item = node[p]
            if isinstance(item, dict) and isinstance(item.get("name"), str) and item["name"]:
                name = item["name"]
            node = item
        elif isinstance(node, dict) and not isinstance(p, int) and p in node:
            node = node[p]
        else:
            node = None
        if isinstance(p, int) and name is None:
            out += f"[{p}]"
        else:
            seg = name if name is not None else str(p)
            out += f".{seg}" if out else seg
    return out or "<root>"


def _members(tp: Any) -> list[Any]:
    return [a for a in get_args(tp) if a is not type(None)]


def _tag(tp: Any) -> str | None:
    if get_origin(tp) is Annotated:
        for meta in get_args(tp)[1:]:
            if isinstance(meta, Tag):
                return meta.tag
    return None


def _strip(tp: Any) -> Any:
    while get_origin(tp) is Annotated:
        tp = get_args(tp)[0]
    return tp


def _type_at(tp: Any, loc: tuple) -> Any:
    """The type at a pydantic error location (union tags included) under the type `tp`; None if unknown."""
    for part in loc:
        tp = _strip(tp)
        origin = get_origin(tp)
        if origin in (Union, types.UnionType):
            members = _members(tp)
            tagged = [m for m in members if _tag(m) == part]
            if tagged:
                tp = tagged[0]
                continue  # the part was the tag: the member's own fields come next
            if len(members) == 1:
                tp = _strip(members[0])
                origin = get_origin(tp)
            else:
                return None
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            field = tp.model_fields.get(part) if isinstance(part, str) else None
            if field is None and "kind" in tp.model_fields and tp.model_fields["kind"].default == part:
                continue  # the tag of a one-member union, which pydantic reduced to the member
            if field is None:
                return None
            tp = field.annotation
        elif origin in (list, tuple, set, frozenset) and isinstance(part, int):
            args = [a for a in get_args(tp) if a is not Ellipsis]
            tp = args[0] if len(args) == 1 or origin is not tuple else (args[part] if part < len(args) else None)
        elif origin is dict:
            tp = get_args(tp)[1]
        else:
            return None
    tp = _strip(tp)
    if get_origin(tp) in (Union, types.UnionType) and len(_members(tp)) == 1:
        tp = _strip(_members(tp)[0])
    return tp


def _fields_of(root: Any, loc: tuple) -> list[str] | None:
    """The field names of the model at `loc` (the location of an unknown field, without it)."""
    tp = _type_at(root, loc) if root is not None else None
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return list(tp.model_fields)
    return None


def validation_lines(exc: ValidationError, data: Any, locations: Located, source: str,
                     model: Any = None) -> list[str]:
    """One `FILE:LINE: field.path: message` line per error; `model` (the validated type) lets an unknown field's
    line list the fields there are."""
    lines = []
    errors = exc.errors()
    for err in errors:
        loc = tuple(err["loc"])
        if err["type"] == "too_short" and any(
            len(o["loc"]) > len(loc) and tuple(o["loc"][: len(loc)]) == loc for o in errors
        ):
            continue  # pydantic also reports a sequence whose items failed as too short
        inner = (err.get("ctx") or {}).get("error")
        if isinstance(inner, FieldPathError):
            loc = loc + inner.path
        path = _data_path(data, loc, last_is_field=err["type"] == "missing" or isinstance(inner, FieldPathError))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            fields = _fields_of(model, loc[:-1])
            msg = "unknown field" + (choices(loc[-1], fields, "fields here") if fields else "")
        elif msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        elif err["type"] == "union_tag_invalid":
            kinds = re.findall(r"'([^']*)'", str(err["ctx"]["expected_tags"]))
            msg = f"unknown kind {err['ctx']['tag']!r}" + choices(err["ctx"]["tag"], kinds, "kinds")
            node = _node_at(data, path)
            if isinstance(node, dict) and "kind" in node:
                path += ("kind",)  # the line (or --set) that wrote the kind
        elif err["type"] == "union_tag_not_found":
            msg = "needs a `kind` field to say which one it is"
        lines.append(f"{location(locations, path, source)}: {dotted(path, data)}: {msg}")
    return lines


def _node_at(data: Any, path: tuple) -> Any:
    for part in path:
        if isinstance(data, dict) and part in data:
            data = data[part]
        elif isinstance(data, list) and isinstance(part, int) and 0 <= part < len(data):
            data = data[part]
        else:
            return None
    return data


def validate(model: type[M], data: Any, locations: Located, source: str) -> M:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise HilmaUserError(validation_lines(exc, data, locations, source, model)) from None


def validate_adapter(adapter: TypeAdapter, data: Any, locations: Located, source: str) -> Any:
    """Like `validate`, for a union type (e.g. Suite) behind a pydantic TypeAdapter."""
    try:
        return adapter.validate_python(data)
    except ValidationError as exc:
        model = getattr(adapter, "_type", None)  # the adapted type, for the fields of an unknown field's line
        raise HilmaUserError(validation_lines(exc, data, locations, source, model)) from None


def load_spec(model: type[M], path: str | Path, overrides: list[str] | None = None) -> M:
    """Load and validate one spec file (with extends and overrides) into `model`."""
    data, locations = load_document(path)
    if overrides:
        data = apply_overrides(data, locations, overrides)
    return validate(model, data, locations, str(path))
