//! `hmctr-assist` allocates nothing per operator sample once running: every subscriber read,
//! the chain, the F/T frame change and the publish. The binary's allocator
//! (`hmctr_runtime::rt_alloc`) serves iceoryx2's per-loan `Rc` from its pool; this test wraps a
//! counting allocator in it and counts what reaches the system while `step` runs.
//!
//! Excluded: the first steps after a peer connects, where iceoryx2 builds the connection.

use std::alloc::System;

use hmctr_assist_service::AssistService;
use hmctr_runtime::alloc_count::{allocations, CountingAlloc};
use hmctr_runtime::rt_alloc::RtAllocator;
use shared_types::{
    assist_fn, AssistConfig, ControllerMode, ExecutiveMode, FsmState, MasterState, ServoState,
};

#[global_allocator]
static GLOBAL: RtAllocator<CountingAlloc<System>> = RtAllocator(CountingAlloc(System));

#[test]
fn a_sample_never_allocates() {
    let instance = format!("assistalloc{}", std::process::id());
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let ipc = hmctr_ipc::Ipc::open_instance("test_assist", &instance).unwrap();
    let mut master = ipc.publisher::<MasterState>().unwrap();
    let mut servo = ipc.publisher::<ServoState>().unwrap();
    let mut config = ipc.publisher::<AssistConfig>().unwrap();
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let mut service = AssistService::new(
        &ipc,
        hmctr_kinematics::Titan2::nominal(),
        &Default::default(),
    )
    .unwrap();
    let cfg = AssistConfig {
        functions: assist_fn::FORCE | assist_fn::PLANAR | assist_fn::VELOCITY,
        goal: [1.3, 0.2, 1.2],
        p1: [1.0, 0.2, 1.2],
        p2: [1.0, 0.5, 1.2],
        reference_wrench: [0.0, 0.0, -20.0, 0.0, 0.0, 0.0],
        safe_distance: 0.05,
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.005,
        rotation_accuracy: 0.06,
        ..Default::default()
    };
    hmctr_runtime::rt_alloc::enter_rt_thread();
    let mut counted = 0;
    let mut step_misses = 0;
    let mut allocs = 0;
    for k in 0..3000u64 {
        let x = k as f64 * 1e-4;
        servo
            .publish(ServoState {
                tool_position: [1.1 + x, 0.3, 1.2 + x],
                tool_orientation: [0.0, 0.0, (x * 3.0).sin(), (x * 3.0).cos()],
                wrench: [1.0, 0.0, -5.0 - x, 0.0, 0.1, 0.0],
                link_healthy: 1,
                ..Default::default()
            })
            .unwrap();
        let m = if k % 1000 < 900 {
            ControllerMode::Teleopas
        } else {
            ControllerMode::Teleop
        };
        mode.publish(ExecutiveMode {
            controller_mode: m as u8,
            fsm_state: FsmState::ManualTeleop as u8,
            ..Default::default()
        })
        .unwrap();
        // A new definition now and then (the chain is rebuilt in place).
        if k % 500 == 0 {
            let mut c = cfg;
            c.goal[0] += x;
            config.publish(c).unwrap();
        }
        master
            .publish(MasterState {
                twist: [0.1, -x, 0.05, 0.0, 0.2, -0.1],
                link_healthy: 1,
                ..Default::default()
            })
            .unwrap();
        // Steady state only: the first steps connect to the new publishers.
        let measure = k >= 20;
        let misses = hmctr_runtime::rt_alloc::rt_pool_misses();
        let (published, n) = allocations(|| service.step());
        if measure {
            allocs += n;
            step_misses += hmctr_runtime::rt_alloc::rt_pool_misses() - misses;
        }
        if measure {
            assert!(published, "step {k} published nothing");
            counted += 1;
        }
    }
    assert_eq!(
        allocs, 0,
        "allocations reached the system allocator in {counted} steps"
    );
    assert_eq!(step_misses, 0, "RT requests the pool could not serve");
}
