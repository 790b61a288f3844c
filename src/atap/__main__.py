from atap.cli import main

raise SystemExit(main())
