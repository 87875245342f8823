"""Tool spec classes by their ``type`` name: the spec of each family in ``cadgrasp.families``."""
from __future__ import annotations

from collections.abc import Mapping

from cadgrasp.families.spec import ToolSpec


class _Specs(Mapping):
    """A read-only view ``type -> spec class`` that follows the family registry."""

    @staticmethod
    def _all() -> dict[str, type[ToolSpec]]:
        from cadgrasp.families import all_families

        return {name: fam.spec for name, fam in all_families().items()}

    def __getitem__(self, name: str) -> type[ToolSpec]:
        return self._all()[name]

    def __iter__(self):
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


FAMILIES: Mapping[str, type[ToolSpec]] = _Specs()
