"""Rerun views of live topics and bags (``rerun_view``).

- `entities`: the entity catalogue; `blueprint`: the needle-insertion blueprint.
- `views`: the logger; `plots`: derived series; `robot`: the 5-DOF robot drawing.
- `decode`: messages to columns; `bag_source`: a bag into the logger; `live`: topics into it.
"""
