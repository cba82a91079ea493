#!/usr/bin/env bash
# Puts Debian's Compose v2 (`docker compose`, the trixie package) into DIR/cli-plugins without
# installing anything system-wide: bookworm, what this machine runs, packages only Compose 1.29
# (`docker-compose`), and the compose file must work with both. apt fetches the package from
# Debian's archive and checks it against the archive's signed index, as it would to install it.
#
#   deploy/compose-v2.sh DIR
#   DOCKER_CONFIG=DIR docker compose version
set -euo pipefail
dir=${1:?usage: deploy/compose-v2.sh DIR}
mkdir -p "$dir/cli-plugins"
if [ -x "$dir/cli-plugins/docker-compose" ]; then exit 0; fi
apt_dir=$(mktemp -d /tmp/socialstar-compose-v2.XXXXXX)
trap 'rm -rf "$apt_dir"' EXIT
mkdir -p "$apt_dir/sources" "$apt_dir/lists/partial" "$apt_dir/cache/archives/partial" "$apt_dir/deb"
cat >"$apt_dir/sources/trixie.sources" <<SOURCES
Types: deb
URIs: http://deb.debian.org/debian
Suites: trixie
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SOURCES
apt_opts=(-q -o Dir::Etc::SourceList=/dev/null -o "Dir::Etc::SourceParts=$apt_dir/sources"
  -o "Dir::State::Lists=$apt_dir/lists" -o "Dir::Cache=$apt_dir/cache" -o Dir::State::Status=/dev/null
  -o APT::Sandbox::User=root)
apt-get "${apt_opts[@]}" update >"$apt_dir/update.log" 2>&1 || { cat "$apt_dir/update.log"; exit 1; }
(cd "$apt_dir/deb" && apt-get "${apt_opts[@]}" download docker-compose >"$apt_dir/download.log" 2>&1) \
  || { cat "$apt_dir/download.log"; exit 1; }
deb=$(ls "$apt_dir"/deb/docker-compose_*.deb)
dpkg-deb -x "$deb" "$apt_dir/root"
install -m 0755 "$apt_dir/root/usr/libexec/docker/cli-plugins/docker-compose" "$dir/cli-plugins/docker-compose"
echo "compose v2 from $(basename "$deb"): DOCKER_CONFIG=$dir docker compose version"
