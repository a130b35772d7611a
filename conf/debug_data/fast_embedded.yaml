# @package data.source
# debug=fast with data=embedded: the documented tiny world (~1 s to generate). Data options without such a
# file keep their source as it is under debug=fast.
n_maps: 3
unseen_maps: 1
map_size: 200.0
path_length: [40.0, 160.0]
episodes: {train: 6, val: 2, test_seen: 3, unseen_map: 3, unseen_object: 3}
progress: false
