#!/usr/bin/env bash
# Print a deb822 apt source for the backports suite of this Debian release, on the archive that
# the machine's own apt sources already use for the release (read from apt's index targets, so
# that no archive host is named here). Exit 1 when the release's archive cannot be found.
#
#   scripts/backports-source.sh > /etc/apt/sources.list.d/backports.sources
set -euo pipefail
codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
[ -n "$codename" ] || { echo "$0: no VERSION_CODENAME in /etc/os-release" >&2; exit 1; }
# apt-get indextargets lists the configured sources (after an apt-get update, with their
# release files): the archive serving "$codename" main.
repo=$(apt-get indextargets --format '$(REPO_URI)' "Release: $codename" "Target-Of: deb" \
    2>/dev/null | sort -u | head -n 1)
[ -n "$repo" ] || { echo "$0: no apt source serves $codename (run apt-get update first)" >&2; exit 1; }
echo "Types: deb"
echo "URIs: $repo"
echo "Suites: $codename-backports"
echo "Components: main"
keyring=/usr/share/keyrings/debian-archive-keyring.gpg
[ ! -f "$keyring" ] || echo "Signed-By: $keyring"
