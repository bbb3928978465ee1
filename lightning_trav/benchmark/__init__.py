"""The benchmark: planned routes vs human driving on held-out scenes, per costmap."""
