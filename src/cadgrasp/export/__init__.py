"""Stage 6, export: the thesis-compatible JSON document, its JSON Schema, and atomic writing."""
from cadgrasp.export.thesis_json import SCHEMA_VERSION, to_document
from cadgrasp.io.grasp_file import load_schema

__all__ = ["SCHEMA_VERSION", "load_schema", "to_document"]
