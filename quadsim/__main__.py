from quadsim.cli import main

raise SystemExit(main())
