//! The server's side of long replies: what is kept, under which id, and for how long.

use shared_types::{KeptReplies, KEPT_REPLIES};

#[test]
fn a_long_reply_is_kept_under_a_fresh_id_and_the_oldest_goes_first() {
    let mut kept = KeptReplies::default();
    // A reply in one part gets id 0 and is never kept.
    assert_eq!(kept.transfer_id(1), 0);
    kept.keep(0, "short");
    assert_eq!(kept.get(0), None);
    let ids: Vec<u64> = (0..=KEPT_REPLIES)
        .map(|k| {
            let id = kept.transfer_id(2);
            kept.keep(id, if k == 0 { "first" } else { "later" });
            id
        })
        .collect();
    assert!(ids.windows(2).all(|w| w[1] > w[0] && w[0] != 0), "{ids:?}");
    // One more than fit: the first is gone, the rest are there.
    assert_eq!(kept.get(ids[0]), None);
    assert!(ids[1..].iter().all(|id| kept.get(*id) == Some(&"later")));
    // Another server's ids (a restart) start past these.
    let restarted = &mut KeptReplies::<()>::default();
    assert!(restarted.transfer_id(2) > ids[0]);
}
