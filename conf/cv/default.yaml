k: 4
shuffle: true
select_by: grouped
