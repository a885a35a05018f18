from companion.cli import main

if __name__ == "__main__":  # the relearning process is spawned: it must not run the CLI again
    raise SystemExit(main())
