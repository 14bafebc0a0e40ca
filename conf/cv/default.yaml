# Every configuration is scored by both: shuffled k-fold (the paper's) and
# leave-one-placement-out (generalisation to a new place). select_by chooses.
k: 4
shuffle: true
select_by: grouped
# 0: one fold per placement (leave one out); n >= 2: GroupKFold(n)
group_folds: 0
