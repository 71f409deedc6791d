"""The shared shape of the absl entry points (agents.train, analysis.evaluate, study.run)."""

import sys

from absl import app
from absl import flags


def run(module_name, define_flags, body, user_errors=(ValueError,), argv=None):
    """Defines the entry point's flags, runs `body()` under absl, and turns user errors into
    'error: <message>' on stderr with exit status 2.

    Flags are defined here, not at import, because the study's job processes import several
    entry-point modules whose flags share names (--workdir, --seed, ...). `define_flags` must
    tolerate being called when its flags exist. Registering them as key flags of sys.argv[0]
    makes `--help` of the console scripts (arm-train, ...) list them.
    """
    define_flags()
    for name in flags.FLAGS.get_key_flags_for_module(module_name):
        flags.FLAGS.register_key_flag_for_module(sys.argv[0], name)

    def _main(args):
        if len(args) > 1:
            raise app.UsageError(f"unexpected arguments {args[1:]}")
        try:
            body()
        except user_errors as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)

    app.run(_main, argv=argv)
