# pre-commit install  (the same checks .ci/run runs before the tests)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format (src/)
        entry: ruff format
        language: system
        types: [python]
        files: ^src/
      - id: mypy
        name: mypy (src/)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
