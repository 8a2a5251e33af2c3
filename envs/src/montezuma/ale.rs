//! A safe handle on one ALE 0.6 emulator (the `ale-sys` crate), set up as `MONTEZUMA.md`
//! says: no sticky actions, ALE's own frame skip 1, quiet logger.

use super::frames::SCREEN;
use super::ram;
use ale_sys as sys;
use std::ffi::CString;
use std::path::Path;
use std::ptr::NonNull;

/// ALE's logger level that prints errors only (its banner and ROM warnings go quiet).
const LOG_ERRORS_ONLY: i32 = 2;

pub struct Ale {
    ale: NonNull<sys::ALEInterface>,
}

// One emulator is driven by one thread at a time; ALE keeps no state shared between
// instances.
unsafe impl Send for Ale {}

/// A saved emulator state, for searching over futures ([`Ale::restore`]).
pub struct State {
    state: NonNull<sys::ALEState>,
}

unsafe impl Send for State {}

impl Drop for State {
    fn drop(&mut self) {
        // SAFETY: made by `cloneState`, deleted once.
        unsafe { sys::deleteState(self.state.as_ptr()) }
    }
}

fn c_string(s: &str) -> CString {
    CString::new(s).expect("no NUL in ALE's setting names")
}

impl Ale {
    /// An emulator running `rom`, which must already have passed [`super::rom::check`]:
    /// ALE ends the process on a ROM it cannot load.
    pub fn open(rom: &Path) -> Result<Self, String> {
        let rom = rom
            .to_str()
            .and_then(|p| CString::new(p).ok())
            .ok_or_else(|| {
                format!(
                    "the ROM path {} is not valid UTF-8 without NUL",
                    rom.display()
                )
            })?;
        // SAFETY: plain calls into ALE's C wrapper; every pointer passed lives for the call.
        unsafe {
            sys::setLoggerMode(LOG_ERRORS_ONLY);
            let ale = NonNull::new(sys::ALE_new()).ok_or("ALE could not allocate an emulator")?;
            let ptr = ale.as_ptr();
            sys::setInt(ptr, c_string("random_seed").as_ptr(), 0);
            sys::setFloat(ptr, c_string("repeat_action_probability").as_ptr(), 0.0);
            sys::setInt(ptr, c_string("frame_skip").as_ptr(), 1);
            sys::setBool(ptr, c_string("color_averaging").as_ptr(), false);
            sys::loadROM(ptr, rom.as_ptr());
            Ok(Self { ale })
        }
    }

    fn ptr(&self) -> *mut sys::ALEInterface {
        self.ale.as_ptr()
    }

    /// One emulator frame with ALE action `action` (0..18); its reward.
    pub fn act(&mut self, action: u32) -> i32 {
        // ALE 0.6 ends the process on an id it does not know.
        assert!(
            action < super::ACTIONS,
            "ALE action {action} is not one of the 18"
        );
        // SAFETY: a live emulator and a legal action id.
        unsafe { sys::act(self.ptr(), action as i32) }
    }

    pub fn game_over(&self) -> bool {
        // SAFETY: a live emulator.
        unsafe { sys::game_over(self.ptr()) }
    }

    pub fn reset_game(&mut self) {
        // SAFETY: a live emulator.
        unsafe { sys::reset_game(self.ptr()) }
    }

    pub fn ram(&self, out: &mut [u8; ram::SIZE]) {
        // SAFETY: ALE copies its 128-byte RAM into `out`.
        unsafe { sys::getRAM(self.ptr(), out.as_mut_ptr()) }
    }

    /// The screen as RGB, 210 × 160 × 3 bytes.
    pub fn screen_rgb(&self, out: &mut [u8]) {
        assert_eq!(out.len(), SCREEN * 3, "screen_rgb: 210 × 160 × 3 bytes");
        // SAFETY: ALE writes exactly width × height × 3 bytes, which `out` holds.
        unsafe { sys::getScreenRGB(self.ptr(), out.as_mut_ptr()) }
    }

    pub fn save(&self) -> State {
        // SAFETY: a live emulator; the copy is owned by the returned `State`.
        let state = unsafe { sys::cloneState(self.ptr()) };
        State {
            state: NonNull::new(state).expect("ALE returns a state"),
        }
    }

    pub fn restore(&mut self, state: &State) {
        // SAFETY: a state cloned from an emulator of the same ROM.
        unsafe { sys::restoreState(self.ptr(), state.state.as_ptr()) }
    }
}

impl Drop for Ale {
    fn drop(&mut self) {
        // SAFETY: made by `ALE_new`, deleted once.
        unsafe { sys::ALE_del(self.ptr()) }
    }
}
