# Local hooks only (the project's own venv): no hook repositories are fetched.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format-check
        name: ruff format (check)
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
        stages: [manual]
