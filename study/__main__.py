"""`python -m study ...`: the study runner's CLI (study.run)."""

from study.run import main

if __name__ == "__main__":
    main()
