# pre-commit install   (once per clone; then every commit runs these)
# Local hooks: they run the ruff and mypy of your environment (pip install -e '.[test]'),
# with the configuration in pyproject.toml, so the hooks and CI cannot disagree.
repos:
  - repo: local
    hooks:
      - id: ruff-lint
        name: ruff check
        entry: python -m ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: python -m ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy (strict on the core, files from pyproject.toml)
        entry: python -m mypy
        language: system
        pass_filenames: false
        types: [python]
