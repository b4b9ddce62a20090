"""`exo-drake keygen FILE`: a new message key for one deployment.

Writes 32 random bytes as 64 hex digits to FILE, readable and writable by
its owner only (mode 0600; :func:`exo_drake.hardware.auth.
generate_key_file`); an existing FILE is never overwritten. Give the same
file to both sides (``exo-drake hardware --key FILE`` and the robot side's
``--key FILE``): each signs its messages with it and acts only on messages
signed with it (docs/security.md).
"""

from __future__ import annotations

import argparse

from exo_drake.hardware.auth import AuthError, generate_key_file

def run(args: argparse.Namespace) -> int:
    try:
        path = generate_key_file(args.file)
    except AuthError as e:
        raise SystemExit(f"exo-drake keygen: error: {e}")
    print(f"key written to {path} (mode 0600): give it to both sides with "
          "--key, over a channel you trust; anyone who has it can command "
          "the exo")
    return 0
