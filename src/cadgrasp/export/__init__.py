"""Stage 6, export: the thesis-compatible JSON document, its JSON Schema, and atomic writing."""
from .thesis_json import SCHEMA_VERSION, load_schema, to_document

__all__ = ["SCHEMA_VERSION", "load_schema", "to_document"]
