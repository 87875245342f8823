"""The pipeline: load part -> sample -> evaluate per tool -> cluster -> rank -> poses -> export (``pipeline``), and tool selection and reachability."""
