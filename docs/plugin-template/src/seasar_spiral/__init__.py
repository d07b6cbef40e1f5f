# SPDX-License-Identifier: Apache-2.0
"""seasar-spiral: a search policy plugin for seasar (its entry point: ``spiral``, group ``seasar.search``).

Nothing is imported here: seasar imports ``seasar_spiral.spiral`` only when a mission flies the policy.
"""
