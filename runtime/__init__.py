"""zenform's runtime: the engines, the distributed runtime and what they write, in rooms.

From the top: ``studies``, ``hosts``, ``launch``, ``lockstep``, ``engine``, ``figures`` and
``recording``, ``results``, ``network`` and ``transport``, ``wire``, then ``errors``. A room
imports only the rooms below it (the import-linter layers in pyproject.toml). This package
imports none of them. docs/architecture.md.
"""
