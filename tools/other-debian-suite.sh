#!/usr/bin/env bash
# The Debian release whose dolfinx we test against besides the host's: 12 <-> 13.
case "$(cut -d. -f1 /etc/debian_version)" in
    12) echo trixie ;;
    13) echo bookworm ;;
    *) echo "unsupported host: Debian $(cat /etc/debian_version)" >&2; exit 1 ;;
esac
