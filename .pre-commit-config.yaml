# The checks CI runs, before each commit:
#   .venv/bin/pip install -e '.[dev]' && .venv/bin/pre-commit install
#   .venv/bin/pre-commit run --all-files                      # by hand, on the whole tree
#   .venv/bin/pre-commit run mkdocs --hook-stage manual       # the docs build too (not on commit)
# Every hook is `repo: local` with `language: system`: it runs the tools of the README's .venv
# (installed by the `dev` extra, versions from pyproject.toml), so `pre-commit install` fetches
# nothing and a hook checks with the same tool and configuration as CI. Each runs over the same
# paths as CI (pass_filenames: false), not just the staged files, and only when a file it
# covers is staged.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check bench tests benchmarks
        language: system
        pass_filenames: false
        types_or: [python, pyi]
        files: ^(bench|tests|benchmarks)/

      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check bench tests benchmarks
        language: system
        pass_filenames: false
        types_or: [python, pyi]
        files: ^(bench|tests|benchmarks)/

      - id: mypy
        name: mypy
        # the packages and per-module strictness come from [tool.mypy] in pyproject.toml
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^(bench/.*\.pyi?|pyproject\.toml)$

      - id: mkdocs
        name: mkdocs build --strict
        entry: .venv/bin/mkdocs build --strict --quiet
        language: system
        pass_filenames: false
        files: ^(docs/|mkdocs\.yml$)
        stages: [manual]
