"""The Zenoh fabric: the one session-config builder (:mod:`.config`), the name tree (:mod:`.keys`), the
declared schemas (:mod:`.schemas`) and message codecs (:mod:`.codecs`), typed pub/sub (:mod:`.bus`).

Every Zenoh session in the project comes from :func:`bridges.zenoh.config.open_session`.
"""
