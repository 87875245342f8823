"""Reading a JSON input file and checking it against a published JSON Schema: one InputError line
naming the file (and, for a schema error, the JSON path) for every problem."""
from __future__ import annotations

import json

from cadgrasp.core.errors import InputError

#: Longest schema message quoted in an error, characters (a failing value can be a whole point set).
_MESSAGE_CHARS = 160


def json_path(parts) -> str:
    """``$.obstacles[0].pose`` for the path parts ``["obstacles", 0, "pose"]``."""
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts)


def load_json(path: str, what: str):
    """The parsed JSON of ``path``; ``what`` names the kind of file in errors ("grasp file")."""
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except FileNotFoundError:
        raise InputError(f"{what} not found", subject=path) from None
    except IsADirectoryError:
        raise InputError(f"is a folder, not a {what}", subject=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"is not valid JSON ({' '.join(str(error).split())})", subject=path) from None


def check_schema(document, schema: dict, what: str, path: str) -> None:
    """InputError ``not a cadgrasp <what>: $.json.path: message`` for the best-matching schema error."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(document))
    if error is None:
        return
    message = " ".join(str(error.message).split())  # one line even for long reprs
    if len(message) > _MESSAGE_CHARS:
        message = message[:_MESSAGE_CHARS - 3] + "..."
    raise InputError(f"not a cadgrasp {what}: {json_path(error.absolute_path)}: {message}", subject=path)
