"""Rerun's usage analytics, off for every rerun process the suite starts (unless opted in)."""

from __future__ import annotations

from typing import Any

__all__ = ['ANALYTICS_OPT_IN', 'disable_analytics']


#: Set to ``1`` to let the rerun processes the suite starts send Rerun's usage analytics.
ANALYTICS_OPT_IN = 'NEEDLE_RERUN_ANALYTICS'


def disable_analytics(env: dict[str, str] | None = None) -> dict[str, str]:
    """Turn off Rerun's anonymous usage analytics for this process and the processes it starts.

    In rerun 0.41 the analytics pipeline (in the ``rerun`` CLI and viewer; the Python logging
    SDK itself sends none) is skipped when the environment variable ``CI`` is set (any value)
    and ``FORCE_RERUN_ANALYTICS`` is not, or when the user config
    (``$XDG_CONFIG_HOME/rerun/analytics.json``, ``rerun analytics disable``) says
    ``analytics_enabled: false``. ``RERUN_ANALYTICS_ENABLED`` is not read by this version. So we
    set ``CI=1`` (keeping an existing value), drop ``FORCE_RERUN_ANALYTICS``, and leave the
    user's config alone. With ``NEEDLE_RERUN_ANALYTICS=1`` in ``env`` nothing is changed: the
    user's own Rerun config (``rerun analytics enable|disable``) decides.

    Args:
        env: Environment to update; `os.environ` by default.

    Returns:
        The updated environment.

    """
    import os

    target: Any = os.environ if env is None else env
    if target.get(ANALYTICS_OPT_IN, '').strip() == '1':
        return target
    target.setdefault('CI', '1')
    target.pop('FORCE_RERUN_ANALYTICS', None)
    return target
