# Sourced by the A/B scripts (cpu_simulate_ab.sh, cpu_grad_cache_ab.sh): given $root, $base (a
# revision) and $new (a revision, or WORKTREE for the working tree), checks both out as detached
# worktrees under a fresh $tmp (removed on exit) and sets src[A], src[B] to their directories.
tmp=$(mktemp -d)
trap 'git -C "$root" worktree remove --force "$tmp/A" >/dev/null 2>&1 || true;
      [ "$new" = WORKTREE ] || git -C "$root" worktree remove --force "$tmp/B" >/dev/null 2>&1 || true;
      rm -rf "$tmp"' EXIT
git -C "$root" worktree add -q --detach "$tmp/A" "$base"
if [ "$new" = WORKTREE ]; then src_b=$root; else git -C "$root" worktree add -q --detach "$tmp/B" "$new"; src_b=$tmp/B; fi
declare -A src=([A]="$tmp/A" [B]="$src_b")
