from sitl.cli import main

raise SystemExit(main())
