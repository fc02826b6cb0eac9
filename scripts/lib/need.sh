# Install-if-missing helpers for the test command and the build scripts (sourced, not run).
#   need_apt CMD PKG...     install Debian packages PKG... unless CMD is on PATH
#   need_apt_pkg PKG...     install Debian packages that are not installed yet
#   need_target TRIPLE...   add rustup targets that are not installed yet
# `apt-get update` runs at most once per process tree that sources this file.

_need_apt_install() {
  if [ -z "${_NEED_APT_UPDATED:-}" ]; then
    echo "need: apt-get update" >&2
    DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=900 update -qq >&2
    export _NEED_APT_UPDATED=1
  fi
  echo "need: apt-get install $*" >&2
  DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=900 install -y -qq --no-install-recommends "$@" >&2
}

need_apt() {
  local cmd=$1; shift
  command -v "$cmd" >/dev/null 2>&1 || _need_apt_install "$@"
}

need_apt_pkg() {
  local missing=() p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] || _need_apt_install "${missing[@]}"
}

need_target() {
  local installed t
  installed=$(rustup target list --installed)
  for t in "$@"; do
    grep -qx "$t" <<<"$installed" || rustup target add "$t" >&2
  done
}
