from usvlink.cli import main

raise SystemExit(main())
